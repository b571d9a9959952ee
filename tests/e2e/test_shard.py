"""Scale-out of the build: shard builds merge, and a torchrun build (gloo, 2 processes), byte-identical to one
process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import build_args

from alfredfc.cli import main
from alfredfc.dataset.format import WORK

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
