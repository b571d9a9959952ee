"""The Dataset loader on the tiny dataset of tests/helpers.py: a finished build in the format of docs/format.md."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from helpers import write_tiny_dataset

from alfredfc.dataset.loader import FetchCarryDataset
from alfredfc.errors import DatasetError
from alfredfc.inspect.validate import validate_dataset
from alfredfc.model.inputs import Text
from alfredfc.training.data import collate, split_instructions


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny"), seed=0)


def test_the_tiny_dataset_is_a_valid_build(tiny):
    """What the loader tests read is what a build writes: `validate` finds nothing wrong, and every sample kind
    and both labels of each mode are there."""
    assert validate_dataset(tiny) == []
    samples = [json.loads(line) for line in (tiny / "samples" / "train.jsonl").read_text().splitlines()]
    assert {s["negative_kind"] for s in samples} == {"none", "region", "instruction", "both"}
    assert {(s["y_targ"], s["y_dest"]) for s in samples} >= {(1, 1), (0, 0)}


def test_items_carry_candidates_context_and_labels(tiny):
    dataset = FetchCarryDataset(tiny, "train", context_regions=4)
    features = np.load(tiny / "regions" / "features.npy")
    sample = json.loads((tiny / "samples" / "train.jsonl").read_text().splitlines()[1])
    item = dataset[1]
    assert item.sample_id == sample["sample_id"] and item.instruction == sample["instruction"]
    assert np.array_equal(item.target.features[0], features[sample["target_region"]])
    assert np.array_equal(item.destination.features[0], features[sample["destination_region"]])
    pair = next(
        json.loads(l)
        for l in (tiny / "pairs.jsonl").read_text().splitlines()
        if json.loads(l)["episode"] == sample["episode"]
    )
    start = pair["destination_regions"][0]
    assert np.array_equal(item.destination_context.features, features[start : start + 4])
    assert item.target_context.mask.all() and (item.y_targ, item.y_dest, item.y) == (
        sample["y_targ"],
        sample["y_dest"],
        sample["y"],
    )
    assert isinstance(dataset.arrays["features"], np.memmap)


def test_context_is_padded_when_the_frame_has_fewer_regions(tiny):
    item = FetchCarryDataset(tiny, "val", context_regions=9)[0]
    assert item.target_context.mask.tolist() == [True] * 6 + [False] * 3
    assert not item.target_context.features[6:].any()


def test_collate_batches_and_pads_text(tiny):
    dataset = FetchCarryDataset(tiny, "test", context_regions=4)

    def tokenize(texts):
        lengths = [len(t.split()) for t in texts]
        ids = torch.zeros(len(texts), max(lengths), dtype=torch.long)
        mask = torch.arange(max(lengths))[None] < torch.tensor(lengths)[:, None]
        return Text(ids.masked_fill(mask, 5), mask)

    batch = collate([dataset[i] for i in range(3)], tokenize)
    assert batch.target.features.shape == (3, 1, 1024) and batch.target_context.mask.shape == (3, 4)
    assert batch.y.dtype == torch.long and batch.text.mask.shape[0] == 3
    assert batch.text.mask.sum(1).tolist() == [len(dataset[i].instruction.split()) for i in range(3)]
    assert split_instructions(tiny, "test") == [s["instruction"] for s in dataset.samples]


def test_bad_input_names_the_file(tmp_path):
    root = write_tiny_dataset(tmp_path / "bad", seed=1, pairs=(4, 2, 2))
    lines = (root / "samples" / "train.jsonl").read_text().splitlines()
    broken = json.loads(lines[0])
    broken["target_region"] = 10_000
    (root / "samples" / "train.jsonl").write_text("\n".join([json.dumps(broken)] + lines[1:]) + "\n")
    with pytest.raises(DatasetError, match=r"train\.jsonl:1: target_region 10000"):
        FetchCarryDataset(root, "train", context_regions=4)
    (root / "samples" / "val.jsonl").write_text("{not json\n")
    with pytest.raises(DatasetError, match=r"val\.jsonl:1: not valid JSON"):
        FetchCarryDataset(root, "val", context_regions=4)
    (root / "regions" / "geometry.npy").unlink()
    with pytest.raises(DatasetError, match="geometry.npy: file not found"):
        FetchCarryDataset(root, "test", context_regions=4)
