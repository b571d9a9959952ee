"""What an install carries: the package list, the recipes and the source manifest in the wheel, ``--version``,
and the lock pinning every dependency the project declares."""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile

import pytest
from helpers import REPO

import alfredfc
from alfredfc.cli import main
from alfredfc.paths import MANIFESTS_DIR, RECIPES_DIR

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def test_version_flag(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"alfredfc {alfredfc.__version__}"
    assert alfredfc.__version__ == PYPROJECT["project"]["version"]


def test_every_package_folder_is_listed_for_the_wheel():
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    on_disk = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "alfredfc").rglob("__init__.py")}
    mapped = PYPROJECT["tool"]["setuptools"]["package-dir"]
    assert listed == on_disk | set(mapped)
    assert mapped == {"alfredfc.recipes": "recipes", "alfredfc.manifests": "manifests", "alfredfc.datasheet": "."}


def test_the_lock_pins_every_declared_dependency():
    pinned = {}
    for line in (REPO / "constraints.txt").read_text(encoding="utf-8").splitlines():
        if line and not line.startswith("#"):
            name, version = line.split("==")
            pinned[re.sub(r"[-_.]+", "-", name).lower()] = version
    project = PYPROJECT["project"]
    declared = project["dependencies"] + [d for extra in project["optional-dependencies"].values() for d in extra]
    for requirement in declared:
        if "python_version <" in requirement:
            continue  # a backport this Python does not install
        name = re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9._-]+", requirement).group()).lower()
        assert name in pinned, f"constraints.txt does not pin {name} (refresh it: bash .ci/lock)"


@pytest.mark.slow
def test_the_wheel_carries_the_recipes_and_the_manifest_and_finds_them(tmp_path):
    """Builds the wheel (no download: the build backend is the installed setuptools), unpacks it alone and asks
    the installed layout, from a folder outside the checkout, where its recipes are."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path / "dist"),
            str(REPO),
        ],
        check=True,
        cwd=tmp_path,
    )
    (wheel,) = (tmp_path / "dist").glob("alfredfc-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for recipe in RECIPES_DIR.glob("*.toml"):
        assert f"alfredfc/recipes/{recipe.name}" in names
    for manifest in MANIFESTS_DIR.glob("*.jsonl"):
        assert f"alfredfc/manifests/{manifest.name}" in names
    assert {
        "alfredfc/model/bert-base-uncased-vocab.txt",
        "alfredfc/model/LICENSE-BERT-VOCAB.txt",
        "alfredfc/export/LICENSE-ALFRED",
        "alfredfc/report/report.css",  # the page's stylesheet, package data
        "alfredfc/datasheet/DATASHEET.md",
    } <= names
    top_level = {name for name in names if name.startswith("alfredfc/datasheet/")}
    assert top_level == {"alfredfc/datasheet/DATASHEET.md"}  # of the repository's top level, only the datasheet
    zipfile.ZipFile(wheel).extractall(tmp_path / "site")
    found = subprocess.run(
        [
            sys.executable,
            "-c",
            (
                "from alfredfc.paths import DATASHEET, DEFAULT_RECIPE, MANIFESTS_DIR; "
                "print(DEFAULT_RECIPE.is_file(), MANIFESTS_DIR, DATASHEET)"
            ),
        ],
        cwd=tmp_path,
        env={"PYTHONPATH": str(tmp_path / "site")},
        capture_output=True,
        text=True,
        check=True,
    )
    inside = tmp_path / "site" / "alfredfc"
    assert found.stdout.split() == ["True", str(inside / "manifests"), str(inside / "datasheet" / "DATASHEET.md")]
