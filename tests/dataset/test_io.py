"""One write discipline: every file alfredfc writes goes through dataset/io.py's atomic writers."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from helpers import REPO

from alfredfc.dataset.io import link_atomic, write_bytes_atomic, write_text_atomic

PACKAGE = REPO / "alfredfc"
WRITERS = PACKAGE / "dataset" / "io.py"
# what is written a piece at a time, and how it stays whole (the io module's docstring says why)
ALLOWED = {
    ("detector/train.py", "open"): "train.log, appended a line per step; its torn last line is dropped",
    ("export/writer.py", "ParquetWriter"): "row groups into a temporary folder renamed whole",
    ("export/writer.py", "write_table"): "the same",
    ("stages/assemble.py", "open"): "a region array's memmap, filled under <name>.tmp and renamed whole",
}
WRITE_METHODS = {
    "write_text",
    "write_bytes",
    "imwrite",
    "save",
    "savez",
    "savez_compressed",
    "savefig",
    "to_csv",
    "to_parquet",
    "write_table",
    "ParquetWriter",
}
SHUTIL_WRITES = {"copyfile", "copy", "copy2", "copytree", "move"}


def _buffers(tree: ast.AST) -> set[str]:
    """Names bound to an in-memory buffer (``io.BytesIO()``, ``io.StringIO()``): writing into them is no file."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
            func = node.value.func
            if (func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")) in ("BytesIO", "StringIO"):
                names |= {target.id for target in node.targets if isinstance(target, ast.Name)}
    return names


def _writes(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    buffers, found = _buffers(tree), []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
        if any(isinstance(arg, ast.Name) and arg.id in buffers for arg in node.args):
            continue
        if name == "open" and isinstance(func, ast.Name):
            modes = list(node.args[1:2] + [k.value for k in node.keywords if k.arg == "mode"])
            if any(isinstance(m, ast.Constant) and set(str(m.value)) & set("wax+") for m in modes):
                found.append(f"{name}:{node.lineno}")
        elif name in WRITE_METHODS or (
            name in SHUTIL_WRITES
            and getattr(func, "value", None) is not None
            and getattr(func.value, "id", "") == "shutil"
        ):
            found.append(f"{name}:{node.lineno}")
    return found


def test_every_file_is_written_through_the_atomic_writers():
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path == WRITERS:
            continue
        relative = path.relative_to(PACKAGE).as_posix()
        for write in _writes(path):
            if (relative, write.split(":")[0]) not in ALLOWED:
                offenders.append(f"{relative}:{write.split(':')[1]} {write.split(':')[0]}")
    assert not offenders, f"writes outside dataset/io.py's atomic writers: {offenders}"


def test_the_scan_sees_a_bare_write(tmp_path):
    module = tmp_path / "m.py"
    module.write_text(
        "import io\nfrom pathlib import Path\nb = io.BytesIO()\nfig.savefig(b)\n"
        "Path('x').write_text('y')\nopen('z', 'a')\nopen('r')\nfig.savefig('p.png')\n"
        "import shutil\nshutil.copyfile('a', 'b')\nnp.zeros(3).copy()\n"
    )
    assert _writes(module) == ["write_text:5", "open:6", "savefig:8", "copyfile:10"]


def test_writers_leave_no_temporary_and_replace_whole(tmp_path):
    target = tmp_path / "deep" / "a.txt"
    write_text_atomic(target, "one\n")
    write_bytes_atomic(target, b"two\n", durable=False)
    link_atomic(target, tmp_path / "b.txt")
    assert target.read_text() == (tmp_path / "b.txt").read_text() == "two\n"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.txt", "b.txt", "deep"]


def test_a_failed_write_names_the_file(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError, match="file"):
        write_text_atomic(tmp_path / "file" / "under-a-file.txt", "x")


def test_the_detector_log_drops_a_torn_last_line(tmp_path):
    from alfredfc.detector.train import LOG_FILE, _log_lines, _truncate_log

    (tmp_path / LOG_FILE).write_text('{"step": 1, "loss": 2.0}\n{"step": 2, "loss": 1.0}\n{"step": 3, "lo')
    assert len(_log_lines(tmp_path)) == 2
    _truncate_log(tmp_path, 1)
    assert (tmp_path / LOG_FILE).read_text() == '{"step": 1, "loss": 2.0}\n'
