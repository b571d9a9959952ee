"""The test suite's own rules (CONTRIBUTING.md, "Set-up and tests"), checked on its sources so a new module keeps
them: no test module imports another or conftest (shared code is tests/helpers.py), `slow` marks tests and never
a whole module, and ../shared is reached only through helpers.SHARED (whose marks say `needs_shared`)."""

from __future__ import annotations

import re
from pathlib import Path

TESTS = Path(__file__).resolve().parent
MODULES = sorted(
    p for p in TESTS.rglob("*.py") if p.name not in ("helpers.py", "conftest.py") and "fixtures" not in p.parts
)
# tests/ mirrors the package: a folder per alfredfc package (e2e: the slow end-to-end CLI runs), the rules above
FOLDERS = ("alfred", "dataset", "detector", "e2e", "export", "inspect", "model", "recipe", "stages", "synth")
FOLDERS += ("training",)


def _offenders(pattern: str) -> list[str]:
    rule = re.compile(pattern, re.MULTILINE)
    return [p.name for p in MODULES if rule.search(p.read_text(encoding="utf-8"))]


def test_no_test_module_imports_another_or_conftest():
    assert _offenders(r"^\s*(from|import) (test_\w+|conftest)\b") == []


def test_slow_marks_tests_not_modules():
    assert _offenders(r"^pytestmark\s*=.*\bslow\b") == []


def test_shared_is_reached_through_helpers():
    assert _offenders(r"""/ ["']shared["']""") == []


def test_tests_mirror_the_package():
    """Every test module sits in the folder of what it tests; the top holds only the whole-tool checks."""
    package = {p.name for p in (TESTS.parent / "alfredfc").iterdir() if (p / "__init__.py").is_file()}
    assert set(FOLDERS) - {"e2e"} <= package
    folders = {p.parent.name for p in MODULES if p.parent != TESTS}
    assert folders == set(FOLDERS)
    top = {p.name for p in MODULES if p.parent == TESTS and p.name.startswith("test_")}
    whole_tool = ("cli", "docs", "layers", "packaging", "safety", "suite_rules")
    assert top <= {f"test_{name}.py" for name in whole_tool}


def test_paths_come_from_helpers():
    """A module's own ``Path(__file__)`` breaks when it moves between folders: REPO, TESTS and FIXTURES are helpers'."""
    assert _offenders(r"Path\(__file__\)") == ["test_interrupt.py", "test_suite_rules.py"]
