"""``alfredfc split``: a new seed changes the splits, keeps balance and disjointness, and keeps the old split."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from alfredfc.cli import main
from alfredfc.dataset.format import SPLITS
from alfredfc.inspect.validate import validate_dataset


@pytest.fixture
def dataset(built_dataset, tmp_path) -> Path:
    """A copy: ``split`` rewrites in place and the session's build must stay as built."""
    return Path(shutil.copytree(built_dataset, tmp_path / "OUT"))


def _samples(out: Path, folder: str = "samples") -> dict[str, list[dict]]:
    return {
        split: [json.loads(line) for line in (out / folder / f"{split}.jsonl").read_text().splitlines()]
        for split in SPLITS
    }


def _episodes(samples: dict[str, list[dict]]) -> dict[str, set[str]]:
    return {split: {row["episode"] for row in rows} for split, rows in samples.items()}


def test_same_seed_reproduces_the_stored_samples(dataset):
    before = {split: (dataset / "samples" / f"{split}.jsonl").read_bytes() for split in SPLITS}
    seed = json.loads((dataset / "manifest.json").read_text())["seed"]
    assert main(["split", str(dataset), "--seed", str(seed)]) == 0
    assert {split: (dataset / "samples" / f"{split}.jsonl").read_bytes() for split in SPLITS} == before


def test_new_seed_changes_splits_keeps_every_sample_once_and_history(dataset):
    old = _samples(dataset)
    old_manifest = (dataset / "manifest.json").read_bytes()
    assert main(["split", str(dataset), "--seed", "7"]) == 0
    new = _samples(dataset)
    assert _episodes(new)["train"] != _episodes(old)["train"]
    ids = [row["sample_id"] for rows in new.values() for row in rows]
    assert len(ids) == len(set(ids))  # every sample exactly once
    for split, rows in new.items():
        assert all(row["split"] == split for row in rows)
        assert sum(row["y"] for row in rows) * 2 == len(rows)  # balanced
    episodes = _episodes(new)
    assert not (
        episodes["train"] & episodes["val"]
        or episodes["train"] & episodes["test"]
        or episodes["val"] & episodes["test"]
    )
    assert (dataset / "history" / "1" / "manifest.json").read_bytes() == old_manifest
    assert _samples(dataset, "history/1/samples") == old
    manifest = json.loads((dataset / "manifest.json").read_text())
    assert manifest["seed"] == 7 and "history/1/samples/train.jsonl" in manifest["files"]
    assert validate_dataset(dataset) == []
    assert main(["split", str(dataset), "--seed", "8"]) == 0
    assert (dataset / "history" / "2" / "manifest.json").is_file() and validate_dataset(dataset) == []


def test_sizes_and_group_by_scene(dataset):
    assert main(["split", str(dataset), "--seed", "3", "--sizes", "20,6,10", "--group-by", "scene"]) == 0
    new = _samples(dataset)
    assert {split: len(rows) for split, rows in new.items()} == {"train": 20, "val": 6, "test": 10}
    manifest = json.loads((dataset / "manifest.json").read_text())
    assert manifest["recipe"]["split"]["sizes"] == {"train": 20, "val": 6, "test": 10}
    assert manifest["recipe"]["split"]["group_by"] == "scene"
    pairs = {p["episode"]: p for p in map(json.loads, (dataset / "pairs.jsonl").read_text().splitlines())}
    scenes = {split: {pairs[row["episode"]]["scene"] for row in rows} for split, rows in new.items()}
    assert not (scenes["train"] & scenes["val"] or scenes["train"] & scenes["test"] or scenes["val"] & scenes["test"])
    assert validate_dataset(dataset) == []


def test_bad_sizes_are_rejected(dataset):
    with pytest.raises(SystemExit):
        main(["split", str(dataset), "--seed", "1", "--sizes", "10,20"])
