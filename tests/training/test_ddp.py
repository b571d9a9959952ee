"""The trainer under torchrun: two gloo processes with DistributedDataParallel train what one process trains."""

from __future__ import annotations

import functools
import json
import operator
import os
import subprocess
import sys

import pytest
import torch
from helpers import TINY_TRAIN_FLAGS, write_tiny_dataset

from alfredfc.cli import main
from alfredfc.torchrun import Ranks
from alfredfc.training.distributed import rank_slice

# the tiny model; dropout 0 so that the only difference between the runs is the order of float sums
FLAGS = ["--steps", "60", *TINY_TRAIN_FLAGS, "--dropout", "0", "--batch-size", "8"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny"), seed=0)


def torchrun(*argv: str, processes: int = 2) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK")}
    command = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node",
        str(processes),
        "-m",
        "alfredfc.cli",
        *argv,
    ]
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)  # a hang guard, not a timing


def without_key_bias(state: dict) -> dict:
    """The weights but the key third of attention in_proj_bias: its true gradient is 0 (softmax ignores a shift
    of every key's score), so Adam turns its float rounding, which differs between the runs, into +-lr steps."""
    state = dict(state)
    for name in [k for k in state if k.endswith("in_proj_bias")]:
        query, _, value = state[name].chunk(3)
        state[name] = torch.cat([query, value])
    return state


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["shefu", "tdu"])
def test_two_process_ddp_run_matches_one_process(tiny, tmp_path, kind):
    one, two = tmp_path / "one", tmp_path / "two"
    torch.set_num_threads(1)
    assert main(["train", str(tiny), "--run-dir", str(one), "--model", kind, *FLAGS, "--threads", "1"]) == 0
    result = torchrun("train", str(tiny), "--run-dir", str(two), "--model", kind, *FLAGS, "--threads", "1")
    assert result.returncode == 0, result.stderr[-3000:]
    a = json.loads((one / "seed-0" / "metrics.json").read_text())
    b = json.loads((two / "seed-0" / "metrics.json").read_text())
    assert [h["step"] for h in a["history"]] == [h["step"] for h in b["history"]] == [20, 40, 60]
    # accuracies may differ by one sample: float rounding can flip a prediction that sits at 0.5
    one_sample = {
        split: 1.0 / len((tiny / "samples" / f"{split}.jsonl").read_text().splitlines()) + 1e-9
        for split in ("val", "test")
    }
    for ha, hb in zip(a["history"], b["history"]):  # the same batches, the averaged gradient: equal to rounding
        assert hb["train_loss"] == pytest.approx(ha["train_loss"], abs=2e-3)
        assert abs(hb["val_accuracy"] - ha["val_accuracy"]) <= one_sample["val"]
    assert abs(b["test_accuracy"] - a["test_accuracy"]) <= one_sample["test"]
    assert a["history"][-1]["train_loss"] < 0.95 * a["history"][0]["train_loss"]  # it learned something
    last_a = without_key_bias(torch.load(one / "seed-0" / "last.pt", weights_only=True)["model"])
    last_b = without_key_bias(torch.load(two / "seed-0" / "last.pt", weights_only=True)["model"])
    assert max(float((last_a[k] - last_b[k]).abs().max()) for k in last_a) < 1e-4
    assert json.loads((two / "summary.json").read_text())["test_accuracy"] == [b["test_accuracy"]]


def test_each_rank_takes_its_share_of_the_batch():
    batch = [5, 3, 9, 1, 7, 2]
    shares = [rank_slice(batch, Ranks(rank, 3)) for rank in range(3)]
    assert shares == [[5, 1], [3, 7], [9, 2]] and sorted(functools.reduce(operator.iadd, shares, [])) == sorted(batch)
    assert rank_slice(batch, Ranks()) == batch
    with pytest.raises(ValueError, match="train.batch_size 6 is not a multiple of the 4 torchrun processes"):
        rank_slice(batch, Ranks(0, 4))
