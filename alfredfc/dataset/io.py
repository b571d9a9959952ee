"""General I/O: atomic writes (nothing alfredfc writes is ever visible under its final name half-written),
canonical JSON, JSONL reading and checksums.

Every writer writes to ``<name>.tmp-<pid>`` in the same folder, flushes and fsyncs, then renames; a rename within
one file system is atomic, so a reader (or a resumed build) sees either the old file or the whole new one. Every
file alfredfc writes goes through here, with two kinds of exception: the synthetic roots skip the fsync
(``durable=False``: thousands of frames, each fsync a disk round trip; a root cut short is written again, never
resumed), and what is written a piece at a time is written under a temporary name and renamed whole (the export's
Parquet folder) or appended to with its torn last line dropped on reading (the detector's ``train.log``, a line per
step).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from alfredfc.errors import DatasetError
from alfredfc.names import is_utf8, printable_tree


def blocking_file(path: Path) -> Path | None:
    """The first ancestor of ``path`` that exists and is not a folder (nothing can be made under it), or None: an
    output under a file would otherwise fail with a bare 'Not a directory'."""
    return next((p for p in reversed(Path(path).parents) if os.path.lexists(p) and not p.is_dir()), None)


def _temporary(path: Path) -> Path:
    return path.with_name(f"{path.name}.tmp-{os.getpid()}")


def _commit(tmp: Path, path: Path) -> None:
    os.replace(tmp, path)


def write_bytes_atomic(path: Path, data: bytes, durable: bool = True) -> None:
    """A failed write (e.g. a full disk) raises OSError naming ``path``: the bare error of write() names no file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            if durable:
                os.fsync(f.fileno())
        _commit(tmp, path)
    except OSError as error:
        raise OSError(error.errno, error.strerror or str(error), str(path)) from error
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: Path, text: str, durable: bool = True) -> None:
    write_bytes_atomic(path, text.encode("utf-8"), durable)


def link_atomic(source: Path, target: Path) -> None:
    """``target`` as a hard link to ``source`` (a copy where the file system cannot link), placed by a rename."""
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = _temporary(target)
    temporary.unlink(missing_ok=True)
    try:
        os.link(source, temporary)
    except OSError:
        shutil.copyfile(source, temporary)
    _commit(temporary, target)


def to_json(value, indent: int | None = None) -> str:
    """Canonical JSON (sorted keys, no NaN): the same data always gives the same bytes. A string that UTF-8 cannot
    take (a file name that is not UTF-8, e.g. in a reject's message) is written ``printable``."""
    text = json.dumps(value, sort_keys=True, ensure_ascii=False, allow_nan=False, indent=indent)
    return (
        text
        if is_utf8(text)
        else json.dumps(printable_tree(value), sort_keys=True, ensure_ascii=False, allow_nan=False, indent=indent)
    )


def write_json_atomic(path: Path, value) -> None:
    write_bytes_atomic(path, (to_json(value, indent=2) + "\n").encode("utf-8"))


def write_jsonl_atomic(path: Path, rows: Iterable[dict]) -> None:
    write_bytes_atomic(path, "".join(to_json(row) + "\n" for row in rows).encode("utf-8"))


def write_npy_atomic(path: Path, array: np.ndarray) -> None:
    """A plain .npy (never pickled: object arrays are refused) that ``np.load(mmap_mode='r')`` maps."""
    if array.dtype == object:
        raise TypeError(f"{path}: refusing to write an object array (it would need pickle)")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path)
    try:
        with open(tmp, "wb") as f:
            np.lib.format.write_array(f, np.ascontiguousarray(array), allow_pickle=False)
            f.flush()
            os.fsync(f.fileno())
        _commit(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def read_jsonl(path: Path, required: Iterable[str] = ()) -> list[dict]:
    """Every line of a JSONL file (blank lines skipped); a DatasetError naming the file (and line) when it is not
    there, a line is not JSON, or a line lacks one of the ``required`` keys."""
    if not Path(path).is_file():
        raise DatasetError(f"{path}: file not found")
    rows = []
    with open(path, "rb") as f:
        for number, line in enumerate(f, start=1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except ValueError as error:  # JSON or UTF-8
                raise DatasetError(f"{path}:{number}: not valid JSON ({error})") from None
            missing = [key for key in required if not isinstance(row, dict) or key not in row]
            if missing:
                raise DatasetError(f"{path}:{number}: missing {', '.join(missing)}")
            rows.append(row)
    return rows


def sha256_file(path: Path, chunk_size: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(chunk_size):
            digest.update(chunk)
    return digest.hexdigest()


def file_checksums(root: Path, relative_paths: Iterable[str]) -> dict[str, str]:
    """sha256 of files under ``root`` keyed by relative POSIX path, sorted."""
    return {relative: sha256_file(root / relative) for relative in sorted(relative_paths)}
