"""Interruptions: a build SIGKILLed at seeded random points of every stage, each rerun resuming the last, ends
byte-identical to an uninterrupted build; no file is ever visible under its final name half-written; a failed
write (injected, or a real full tmpfs) is a clear error and the rerun resumes.

Run as a script, this file is the build that kills itself: ``python test_interrupt.py STAGE N BUILD-ARGS...``
sends SIGKILL to its own process at the N-th event of STAGE (a torn write leaves half a temporary file first);
``python test_interrupt.py --file-size-limit BYTES BUILD-ARGS...`` is the build under a file-size limit (``ulimit
-f``: a write past it fails with EFBIG, SIGXFSZ ignored), a full disk that needs no root.
"""

from __future__ import annotations

import errno
import json
import os
import random
import re
import resource
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from alfredfc.cli import main

TESTS = Path(__file__).resolve().parents[1]  # helpers.py, for the killed build this file runs as a script
sys.path.insert(0, str(TESTS))
from helpers import build_args

LIMIT = ("--limit", "3")
# stage -> how many events of it a 3-episode build has (the kill point is drawn from 1..n)
STAGES = {
    "scan": 20,
    "extract": 3,
    "detect": 10,
    "chunk": 5,
    "assemble": 7,
    "samples": 3,
    "rejects": 1,
    "manifest": 1,
    "cleanup": 1,
}


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _write_stage(path: Path) -> str:
    parts = path.parts
    if ".work" in parts:
        return "chunk" if "chunks" in parts or "images" in parts else "state"
    if "images" in parts or path.name == "pairs.jsonl":
        return "assemble"
    if "samples" in parts:
        return "samples"
    return path.name.split(".")[0]  # rejects, manifest


def _install_kill(stage: str, nth: int) -> None:
    """Patch the build so that the nth event of ``stage`` kills this process."""
    from alfredfc.alfred import walk
    from alfredfc.dataset import io
    from alfredfc.stages import assemble, chunks, extract, pipeline

    count = {"n": 0}

    def due() -> bool:
        count["n"] += 1
        return count["n"] == nth

    if stage == "scan":
        scan = walk._scan
        walk._scan = lambda *a: _die() if due() else scan(*a)
    elif stage == "extract":
        extract_pair = extract.extract_pair
        extract.extract_pair = lambda *a: _die() if due() else extract_pair(*a)
    elif stage == "detect":
        from alfredfc.detector import model  # the region sources' loader (alfredfc.region_sources), found at call time

        load = model.load_region_source

        def load_and_arm(*a):
            detector = load(*a)
            forward = detector.regions_for_boxes

            def timed(*a, **k):
                threading.Timer(0.1 * nth, _die).start()
                return forward(*a, **k)

            detector.regions_for_boxes = timed
            return detector

        model.load_region_source = load_and_arm
    elif stage == "cleanup":
        rmtree = pipeline.shutil.rmtree

        def torn_rmtree(path, *a, **k):
            if Path(path).name == ".work" and due():
                (Path(path) / "build.json").unlink()
                _die()
            return rmtree(path, *a, **k)

        pipeline.shutil.rmtree = torn_rmtree
    else:
        whole = io.write_bytes_atomic

        def torn(path, data):
            if _write_stage(Path(path)) == stage and due():
                path.parent.mkdir(parents=True, exist_ok=True)
                path.with_name(f"{path.name}.tmp-{os.getpid()}").write_bytes(data[: len(data) // 2])
                _die()
            whole(path, data)

        io.write_bytes_atomic = chunks.write_bytes_atomic = assemble.write_bytes_atomic = torn


def tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def baseline(synth_root, tmp_path_factory) -> dict[str, bytes]:
    out = tmp_path_factory.mktemp("uninterrupted") / "out"
    assert main(build_args(synth_root, out, *LIMIT)) == 0
    return tree(out)


def _assert_nothing_half_written(out: Path, baseline: dict[str, bytes]) -> None:
    for relative, data in tree(out).items():
        name = Path(relative).name
        if ".tmp-" in name or name.endswith(".npy.tmp"):
            continue  # a temporary name: the next run removes it
        if relative in baseline:
            assert data == baseline[relative], f"{relative} is visible but not whole"
        elif name.endswith(".json"):
            json.loads(data)
        elif name.endswith(".npz"):
            with np.load(out / relative, allow_pickle=False) as chunk:
                [chunk[key] for key in chunk.files]
        else:
            assert name.endswith(".png") and data.endswith(b"IEND\xaeB`\x82"), relative


@pytest.mark.slow
def test_killed_in_every_stage_resumes_to_the_same_bytes(synth_root, baseline, tmp_path):
    rng = random.Random(20240611)
    out = tmp_path / "out"
    for stage, events in STAGES.items():
        nth = rng.randint(1, events)
        child = subprocess.run(
            [sys.executable, __file__, stage, str(nth), *build_args(synth_root, out, *LIMIT)],
            capture_output=True,
            text=True,
            timeout=900,
        )  # a hang guard
        assert child.returncode == -signal.SIGKILL, f"{stage}#{nth} did not kill the build:\n{child.stderr[-2000:]}"
        assert not (out / "manifest.json").exists() or stage == "cleanup"
        _assert_nothing_half_written(out, baseline)
    assert main(build_args(synth_root, out, *LIMIT)) == 0
    assert tree(out) == baseline


@pytest.mark.slow
def test_a_failed_write_is_a_clear_error_and_the_rerun_resumes(synth_root, baseline, tmp_path, monkeypatch, capsys):
    from alfredfc.stages import assemble

    whole = assemble.write_bytes_atomic

    def full_disk(path, data):
        if _write_stage(Path(path)) == "assemble":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        whole(path, data)

    out = tmp_path / "out"
    monkeypatch.setattr(assemble, "write_bytes_atomic", full_disk)
    assert main(build_args(synth_root, out, *LIMIT)) == 1
    error = capsys.readouterr().err
    assert str(out / "images" / "000000-target.jpg") in error and "No space left on device" in error
    assert "rerun the same command to resume" in error
    monkeypatch.setattr(assemble, "write_bytes_atomic", whole)
    assert main(build_args(synth_root, out, *LIMIT)) == 0
    assert "resumed: 1 chunk(s)" in capsys.readouterr().out
    assert tree(out) == baseline


@pytest.mark.slow
def test_a_full_tmpfs_is_a_clear_error_and_the_rerun_resumes(synth_root, baseline, tmp_path, capsys):
    mount = tmp_path / "small-disk"
    mount.mkdir()
    size = sum(len(data) for data in baseline.values()) // 2
    if (
        os.geteuid() != 0
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount)], capture_output=True
        ).returncode
        != 0
    ):
        pytest.skip("cannot mount a tmpfs here (needs root); the injected-OSError test covers the error path")
    try:
        out = mount / "out"
        assert main(build_args(synth_root, out, *LIMIT)) == 1
        error = capsys.readouterr().err
        assert "No space left on device" in error and f"{out}/" in error and "rerun the same command" in error
        assert "the rest of the build needs " in error and f" MiB in {out} (" in error and " is free there" in error
        subprocess.run(["mount", "-o", "remount,size=256m", str(mount)], check=True)
        assert main(build_args(synth_root, out, *LIMIT)) == 0
        assert tree(out) == baseline
    finally:
        subprocess.run(["umount", str(mount)], check=True)


def _limit_file_size(limit: int) -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))


# (--limit, the file-size limit in bytes, the file it stops the build at): no destination frame (120-150 KB) fits
# under 100 KB, so the first chunk stops; under 520 KB the chunks (at most 480 KB) fit and the assembled
# regions/features.npy of all 20 episodes (570 KB) does not
FILE_SIZE_LIMITS = [(LIMIT, 100_000, ".work/images/000000-00-destination.png"), ((), 520_000, "regions/features.npy")]


@pytest.mark.slow
@pytest.mark.parametrize(("limit", "file_size", "stopped_at"), FILE_SIZE_LIMITS)
def test_a_file_size_limit_stops_the_build_cleanly_and_the_rerun_resumes(
    synth_root, request, tmp_path, limit, file_size, stopped_at
):
    """The build stops with one line naming OUT, the file, the space the rest needs and what is free; nothing is
    visible half-written; rerun without the limit, it resumes to the bytes of an uninterrupted build."""
    whole = request.getfixturevalue("baseline") if limit else tree(request.getfixturevalue("built_dataset"))
    out = tmp_path / "out"
    args = [sys.executable, __file__, "--file-size-limit", str(file_size), *build_args(synth_root, out, *limit)]
    child = subprocess.run(args, capture_output=True, text=True, timeout=900)
    error = child.stderr.strip().splitlines()[-1]
    assert child.returncode == 1 and "Traceback" not in child.stderr, child.stderr[-2000:]
    assert error.startswith(f"alfredfc build: error: {out}: cannot write {out / stopped_at}"), error
    assert "(File too large)" in error and "rerun the same command to resume" in error, error
    figure = re.search(rf"the rest of the build needs ([\d.]+) MiB in {re.escape(str(out))} \(", error)
    needed = float(figure.group(1)) * 2**20
    size = sum(len(data) for data in whole.values())
    if limit:  # no chunk finished: a bound, never below what the build writes
        assert needed >= size and "at most" in error, error
    else:  # measured on the finished chunks: the final files' size, within what JSON files and zip headers make
        assert 0.8 * size <= needed <= 1.5 * size and "as measured on 2 finished chunk(s)" in error, (needed, size)
    assert not (out / "manifest.json").exists()
    _assert_nothing_half_written(out, whole)
    assert main(build_args(synth_root, out, *limit)) == 0
    assert tree(out) == whole


if __name__ == "__main__":
    if sys.argv[1] == "--file-size-limit":
        _limit_file_size(int(sys.argv[2]))
    else:
        _install_kill(sys.argv[1], int(sys.argv[2]))
    sys.exit(main(sys.argv[3:]))


@pytest.mark.parametrize("command", [["synth", "--episodes", "2"], ["demo", "--episodes", "2"]])
def test_a_file_size_limit_is_an_error_line_not_a_silent_kill(tmp_path, command):
    """Under a user's own `ulimit -f` the command ends with one error line naming the file, exit status 1: CPython
    ignores SIGXFSZ at start-up (whose default would kill the process without a word), so the write fails with
    EFBIG, which the CLI reports; this pins that premise for every command that writes."""

    def limit_only() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))

    out = tmp_path / "out"
    child = subprocess.run(
        [sys.executable, "-m", "alfredfc.cli", command[0], "--out", str(out), *command[1:]],
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=limit_only,
    )
    assert child.returncode == 1, (child.returncode, child.stderr[-2000:])  # -25: killed by SIGXFSZ
    last = child.stderr.strip().splitlines()[-1]
    assert "Traceback" not in child.stderr and f"{out}/" in last and ("File too large" in last or "space" in last), last
