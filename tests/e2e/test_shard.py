"""Scale-out of the build: shard builds merge, and a torchrun build (gloo, 2 processes), byte-identical to one
process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import build_args

from alfredfc.cli import main
from alfredfc.dataset.format import WORK
from alfredfc.dataset.io import write_json_atomic
from alfredfc.stages.chunks import ChunkStore
from alfredfc.stages.shard import shard_chunks

# the smallest torchvision Faster R-CNN: every build here is one-process vs sharded, so any backbone shows it
SMALL = ("--set", 'detector.backbone="resnet18"')


def tree_bytes(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def assert_same_tree(actual: Path, expected: Path) -> None:
    got, want = tree_bytes(actual), tree_bytes(expected)
    assert sorted(got) == sorted(want)
    differing = [name for name in want if got[name] != want[name]]
    assert not differing, f"files that differ from the one-process build: {differing}"


@pytest.fixture(scope="module")
def one_process(synth_root, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("one-process") / "out"
    assert main(build_args(synth_root, out, *SMALL)) == 0
    return out


@pytest.fixture(scope="module")
def shards(synth_root, tmp_path_factory) -> list[Path]:
    base = tmp_path_factory.mktemp("shards")
    dirs = [base / f"shard-{i}" for i in range(2)]
    for index, shard_dir in enumerate(dirs):
        assert main(build_args(synth_root, shard_dir, *SMALL, "--num-shards", "2", "--shard-index", str(index))) == 0
    return dirs


@pytest.mark.slow
def test_shard_builds_only_its_chunks(shards):
    for index, shard_dir in enumerate(shards):
        assert [p.name for p in shard_dir.iterdir()] == [WORK]  # no final files: those are merge's
        chunks = sorted(p.stem for p in (shard_dir / WORK / "chunks").glob("*.json"))
        assert chunks == [f"{index:06d}"]  # 20 episodes = chunks 0 and 1 of 16 pairs


@pytest.mark.slow
def test_merged_shards_equal_one_process_build(shards, one_process, tmp_path, capsys):
    out = tmp_path / "merged"
    assert main(["merge", "--out", str(out), *map(str, reversed(shards))]) == 0  # order of the shards is free
    assert "image pairs" in capsys.readouterr().out
    assert_same_tree(out, one_process)
    assert all((d / WORK / "shard.json").is_file() for d in shards)  # the shards are left for the user
    assert main(["merge", "--out", str(out), *map(str, shards)]) == 0  # finished: found, not redone
    assert_same_tree(out, one_process)


@pytest.mark.slow
def test_merge_refuses_an_incomplete_set_of_shards(shards, tmp_path, capsys):
    assert main(["merge", "--out", str(tmp_path / "a"), str(shards[0])]) == 1
    assert "need each of shards 0..1 of 2 exactly once" in capsys.readouterr().err
    assert main(["merge", "--out", str(tmp_path / "b"), str(shards[0]), str(shards[0])]) == 1
    assert "exactly once" in capsys.readouterr().err
    assert main(["merge", "--out", str(tmp_path / "c"), str(shards[0]), str(tmp_path)]) == 1
    assert f"{tmp_path}: not a finished shard build" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()


@pytest.mark.slow
def test_merge_refuses_a_shard_of_another_build(synth_root, shards, tmp_path, capsys):
    other = tmp_path / "other-limit"  # --limit 16: one chunk, so shard 1 of 2 has none to detect
    assert main(build_args(synth_root, other, *SMALL, "--limit", "16", "--num-shards", "2", "--shard-index", "1")) == 0
    assert main(["merge", "--out", str(tmp_path / "out"), str(shards[0]), str(other)]) == 1
    assert f"{other}: a shard of another build" in capsys.readouterr().err


@pytest.mark.slow
def test_merge_refuses_a_shard_with_a_missing_chunk(shards, tmp_path, capsys):
    broken = tmp_path / "broken"
    subprocess.run(["cp", "-a", str(shards[1]), str(broken)], check=True)
    (broken / WORK / "chunks" / "000001.npz").unlink()
    assert main(["merge", "--out", str(tmp_path / "out"), str(shards[0]), str(broken)]) == 1
    assert f"{broken}: chunk 000001.npz of shard 1 is missing" in capsys.readouterr().err


@pytest.mark.slow
def test_merge_refuses_shards_that_read_another_root(shards, tmp_path, capsys):
    changed = tmp_path / "changed"
    subprocess.run(["cp", "-a", str(shards[1]), str(changed)], check=True)
    marker_path = changed / WORK / "shard.json"
    marker = json.loads(marker_path.read_text())
    marker["source"]["fingerprint"] = "0" * 64  # as if an episode had changed between the shard builds
    marker_path.write_text(json.dumps(marker))
    assert main(["merge", "--out", str(tmp_path / "out"), str(shards[0]), str(changed)]) == 1
    assert f"{changed}: read other ALFRED files than {shards[0]}" in capsys.readouterr().err


def _edit_arrays(change):
    """An edit of a shard's first chunk's region arrays: ``change(arrays, entries)`` changes them in place."""

    def edit(shard: Path) -> None:
        store = ChunkStore.of(shard)
        index = shard_chunks(store.read_marker())[0]
        arrays, entries = store.arrays(index), next(store.entries([index]))[1]
        change(arrays, [e for e in entries if "reject" not in e])
        np.savez(store.work / "chunks" / f"{index:06d}.npz", **arrays)

    return edit


def _edit_entries(change):
    """An edit of the first pair entry of a shard's first chunk: ``change(entry)``."""

    def edit(shard: Path) -> None:
        store = ChunkStore.of(shard)
        path = store.entries_file(shard_chunks(store.read_marker())[0])
        entries = json.loads(path.read_text())
        change(next(e for e in entries if "reject" not in e))
        path.write_text(json.dumps(entries) + "\n")

    return edit


def _first_rows(arrays, entries):
    """The rows of the first pair's target regions in its chunk's arrays."""
    return np.flatnonzero(arrays["slot"] == entries[0]["slot"])[: entries[0]["n_target_regions"]]


def _iou_of_a_miss(arrays, entries):
    rows = _first_rows(arrays, entries)
    arrays["iou"][rows[np.argmin(arrays["iou"][rows])]] = 0.95  # a clear miss claimed to be a hit


def _box_outside(arrays, entries):
    arrays["boxes"][_first_rows(arrays, entries)[0], 2] = 400.0


def _nan_feature(arrays, entries):
    arrays["features"][_first_rows(arrays, entries)[0], 5] = np.nan


# (edit, what the refusal must say beyond the shard and its chunk file)
SHARD_EDITS = [
    (_edit_arrays(_iou_of_a_miss), "disagree with the IoU of regions/boxes.npy"),
    (_edit_arrays(_box_outside), "boxes outside the 300x300 frame"),
    (_edit_arrays(_nan_feature), "regions/features.npy: holds NaN or infinite values"),
    (_edit_entries(lambda e: e.update(target_box=[0.0, 0.0, 299.0, 299.0])), "disagree with the IoU"),
    (_edit_entries(lambda e: e.update(mask_confidence=0.5)), "mask_confidence 0.5"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("edit", "message"), SHARD_EDITS)
def test_merge_refuses_an_edited_and_re_signed_shard(shards, tmp_path, capsys, edit, message):
    """The shard's signatures are recomputed after the edit, so only merge's content checks can see it."""
    edited = tmp_path / "edited"
    subprocess.run(["cp", "-a", str(shards[1]), str(edited)], check=True)
    edit(edited)
    store = ChunkStore.of(edited)
    marker = store.read_marker()
    write_json_atomic(store.work / "shard.json", {**marker, "files": store.signatures(shard_chunks(marker))})
    capsys.readouterr()
    assert main(["merge", "--out", str(tmp_path / "out"), str(shards[0]), str(edited)]) == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error, error
    assert f"{edited}: shard 1 of 2 fails the content checks of `alfredfc validate`" in error, error
    chunk = store.entries_file(shard_chunks(marker)[0])
    assert message in error and (f"{chunk}, episode " in error or "regions/" in error), error
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["edited"]  # the scratch folder is gone


def test_merge_help_says_what_it_checks(capsys):
    with pytest.raises(SystemExit):
        main(["merge", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for checked in ("sha256", "content checks of `alfredfc validate`", "labels against IoUs", "negative kinds"):
        assert checked in text, checked


def test_shard_flags_are_checked(synth_root, tmp_path, capsys):
    assert main(build_args(synth_root, tmp_path / "x", "--num-shards", "2")) == 1
    assert "--num-shards and --shard-index go together" in capsys.readouterr().err
    assert main(build_args(synth_root, tmp_path / "y", "--num-shards", "2", "--shard-index", "2")) == 1
    assert "shard index 2 of 2" in capsys.readouterr().err
    assert main(build_args(synth_root, tmp_path / "z", "--distributed")) == 1
    assert "start the build with torchrun" in capsys.readouterr().err


@pytest.mark.slow
def test_torchrun_build_on_two_gloo_processes_equals_one_process_build(synth_root, one_process, tmp_path):
    out = tmp_path / "distributed"
    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK")}
    command = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node",
        "2",
        "-m",
        "alfredfc.cli",
        *build_args(synth_root, out, *SMALL, "--distributed", "--threads", "2"),
    ]
    # --threads 2: the thread count the one-process build ran with (conftest), recorded in the manifest
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)  # a hang guard
    assert result.returncode == 0, result.stderr[-3000:]
    assert "image pairs" in result.stdout and "shard 1 of 2" in result.stdout
    assert_same_tree(out, one_process)


# the merge under a file-size limit (``ulimit -f``, SIGXFSZ ignored so that a write past it fails with EFBIG)
LIMITED_MERGE = """import resource, signal, sys
from alfredfc.cli import main
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.slow
def test_a_merge_out_of_space_says_what_it_needs_and_the_rerun_finishes(shards, one_process, tmp_path, capsys):
    """The limit lies between the shards' largest file and the merged regions/features.npy, so the chunks gather
    and the shards' content checks pass, and the merge stops at the final arrays."""
    largest = max(p.stat().st_size for shard in shards for p in (shard / WORK).rglob("*") if p.is_file())
    features = (one_process / "regions" / "features.npy").stat().st_size
    assert features > 1.05 * largest, (features, largest)
    out = tmp_path / "merged"
    limit = str((largest + features) // 2)
    args = [sys.executable, "-c", LIMITED_MERGE, limit, "merge", "--out", str(out), *map(str, shards)]
    child = subprocess.run(args, capture_output=True, text=True, timeout=900)
    error = child.stderr.strip().splitlines()[-1]
    assert child.returncode == 1 and "Traceback" not in child.stderr, child.stderr[-2000:]
    assert error.startswith(f"alfredfc merge: error: {out}: cannot write {out / 'regions' / 'features.npy'}"), error
    assert "the rest of the build needs " in error and "as measured on 2 finished chunk(s)" in error, error
    assert "is free there" in error and "rerun the same command to resume" in error, error
    assert not (out / "manifest.json").exists() and not (out / "regions" / "features.npy").exists()
    assert main(["merge", "--out", str(out), *map(str, shards)]) == 0
    assert_same_tree(out, one_process)
