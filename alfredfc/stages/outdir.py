"""The output folder's state: one writer at a time, what a finished or unfinished build of a key looks like, and
what a failed write becomes.

A build is started in OUT by writing ``.work/build.json`` (its build key); a rerun with the same key resumes, one
with another key is refused unless ``--force`` clears the alfredfc entries. ``manifest.json`` marks a finished build.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

from alfredfc.alfred.walk import ALL_SPLITS, SPLIT_PARENTS
from alfredfc.dataset.format import ENTRIES, WORK, read_manifest
from alfredfc.dataset.io import blocking_file, write_json_atomic
from alfredfc.errors import BuildError


@contextmanager
def claimed(out: Path, alfred_root: Path | None = None):
    """OUT held by this process alone (``output_lock``), with a failed write under it as a BuildError; an OUT that
    is, holds or lies in the split folders of ``alfred_root`` is refused first."""
    if alfred_root is not None:
        check_out_beside_root(out, alfred_root)
    with write_failures_as_build_errors(out), output_lock(out):
        yield


def check_out_beside_root(out: Path, alfred_root: Path) -> None:
    """BuildError when OUT is the ALFRED root, holds it, or lies in its split folders (where the walk reads and
    --force would delete): the dataset goes to a folder of its own."""
    out_real, root_real = Path(os.path.realpath(out)), Path(os.path.realpath(alfred_root))
    if out_real == root_real:
        raise BuildError(
            f"--out {out}: is the ALFRED root; the dataset needs a folder of its own outside it, e.g. "
            f"{out_real.parent / 'alfred-fc'}"
        )
    if root_real.is_relative_to(out_real):
        raise BuildError(
            f"--out {out}: holds the ALFRED root {alfred_root}; the dataset needs a folder of its own outside it"
        )
    for name in SPLIT_PARENTS + ALL_SPLITS:
        if out_real.is_relative_to(root_real / name):
            raise BuildError(
                f"--out {out}: inside the ALFRED root's {name}/, which the build reads; choose a folder outside it"
            )


@contextmanager
def output_lock(out: Path):
    """One writer per output folder: an exclusive flock on the folder itself (no lock file to leave behind), which
    the OS drops when its holder dies, so a killed build never leaves it stuck; a second writer is refused."""
    if os.path.lexists(out) and not out.is_dir():
        raise BuildError(f"--out {out}: exists and is not a folder; choose another --out")
    blocking = blocking_file(out)
    if blocking is not None:
        raise BuildError(
            f"--out {out}: {blocking} is a file, not a folder, so nothing can be made under it; choose another --out"
        )
    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BuildError(
                f"{out}: another alfredfc build or merge is writing into it; wait for it to end and "
                "rerun (a killed one holds no lock)"
            ) from None
        yield
    finally:
        os.close(fd)


@contextmanager
def write_failures_as_build_errors(out: Path):
    """A failed write under OUT (or a full disk) becomes a BuildError that says the work is kept for a rerun."""
    try:
        yield
    except OSError as error:
        if not _is_output_failure(error, out):
            raise
        where = error.filename or out
        raise BuildError(
            f"{where}: cannot write ({error.strerror or error}); the finished work is kept in "
            f"{out / WORK}: free disk space (or fix the cause) and rerun the same command "
            "to resume"
        ) from error


# a full disk, a full quota, a file-size limit (``ulimit -f``, with SIGXFSZ ignored): more space is the remedy
OUT_OF_SPACE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


@contextmanager
def space_reported(out: Path, needed: Callable[[], tuple[int, str]]):
    """A write under OUT refused for want of space becomes a BuildError naming the folder, the space the rest of the
    build needs there (``needed()``: bytes, and how they were found) and what is free, so the user knows how much to
    free before the rerun resumes."""
    try:
        yield
    except OSError as error:
        if error.errno not in OUT_OF_SPACE:
            raise
        size, how = needed()
        raise BuildError(
            f"{out}: cannot write {error.filename or 'a file'} ({error.strerror or error}); the rest of the build "
            f"needs {_mib(size)} in {out} ({how}), {_mib(shutil.disk_usage(out).free)} is free there: free space "
            f"(or lift the limit) and rerun the same command to resume, the finished work is kept in {out / WORK}"
        ) from error


def _mib(size: int) -> str:
    return f"{size / 2**30:,.1f} GiB" if size >= 2**30 else f"{size / 2**20:.1f} MiB"


def _is_output_failure(error: OSError, out: Path) -> bool:
    """A full disk or quota, or any failure on a file under OUT (not, say, a missing ALFRED root)."""
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    return bool(error.filename) and Path(os.path.realpath(error.filename)).is_relative_to(os.path.realpath(out))


def finished_build_matches(out: Path, key: dict) -> bool:
    """OUT holds a finished build of ``key``; leftover .work of a build killed while it cleaned up is removed."""
    try:
        manifest = read_manifest(out)
    except (FileNotFoundError, ValueError):  # none, or a broken one: not this finished build
        return False
    if manifest.get("build_key") != key:
        return False
    shutil.rmtree(out / WORK, ignore_errors=True)
    return True


def prepare_out(out: Path, key: dict, force: bool) -> None:
    """Refuse a non-empty folder that is not (a start of) this build, unless --force clears our entries from it."""
    out.mkdir(parents=True, exist_ok=True)
    state = out / WORK / "build.json"
    same = state.is_file() and _read_json_or_none(state) == key
    if not same and any(out.iterdir()):
        if not force:
            raise BuildError(
                f"{out}: not empty and not an unfinished build of this recipe and root; "
                "choose another --out or pass --force to replace the alfredfc output in it"
            )
        for entry in ENTRIES:
            path = out / entry
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
    if same:
        _remove_temporaries(out)
    else:
        write_json_atomic(state, key)


def _read_json_or_none(path: Path):
    try:
        return json.loads(path.read_bytes())
    except ValueError:
        return None


def _remove_temporaries(out: Path) -> None:
    """The half-written files a killed build left (``*.tmp-<pid>``, ``regions/*.npy.tmp``): never part of OUT."""
    for path in sorted(out.rglob("*")):
        if path.is_file() and (".tmp-" in path.name or path.name.endswith(".npy.tmp")):
            path.unlink()
