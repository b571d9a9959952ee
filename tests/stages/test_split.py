"""Splitting: disjoint groups, sources, sizes, shortfalls, no duplicates, determinism."""

import dataclasses
from collections import Counter

import pytest
from helpers import make_pool

from alfredfc.recipe import parse_section
from alfredfc.recipe.build import SampleConfig, SplitConfig
from alfredfc.stages.samples import sample_capacity
from alfredfc.stages.split import make_splits, task_folder

SIZES = {"train": 400, "val": 60, "test": 70}


def _source(index: int) -> str:
    return "train" if index < 150 else ("valid_seen" if index < 170 else "valid_unseen")


def _pool(scene_of=lambda i: 1 + i % 7):
    return make_pool(190, seed=1, split_of=_source, scene_of=scene_of)


def _all_samples(result):
    return [s for split in ("train", "val", "test") for s in result.samples[split]]


def test_sizes_balance_and_disjoint_episodes():
    result = make_splits(_pool(), SplitConfig(sizes=SIZES), SampleConfig(), seed=0)
    for split, size in SIZES.items():
        samples = result.samples[split]
        assert len(samples) == size and result.shortfalls[split] == 0
        assert sum(s.y for s in samples) == size // 2
        assert {s.split for s in samples} == {split}
        # images and borrowed instructions both come from the split's own episodes
        assert {result.assignment[s.episode] for s in samples} == {split}
        assert {result.assignment[s.instruction_episode] for s in samples} == {split}
        assert result.counts[split]["samples"] == size
        assert result.counts[split]["positives"] == result.counts[split]["negatives"]
    ids = [s.sample_id for s in _all_samples(result)]
    assert len(ids) == len(set(ids))
    assert len(result.assignment) == 190 and not result.excluded


def test_test_only_from_valid_sources_and_val_share_by_capacity():
    pairs = _pool()
    result = make_splits(pairs, SplitConfig(sizes=SIZES), SampleConfig(), seed=3)
    split_of = Counter()
    for pair in pairs:
        split = result.assignment[pair.episode]
        assert (split == "test") == (pair.alfred_split in ("valid_seen", "valid_unseen"))
        split_of[split] += sample_capacity(pair, SampleConfig())
    share = split_of["val"] / (split_of["val"] + split_of["train"])
    assert abs(share - 60 / 460) < 0.02


def test_task_folders_never_straddle_train_and_val_by_default():
    """Three trials per ALFRED task folder (ALFRED's layout): by default a folder is in one split; grouping by
    episode (the earlier default) puts siblings on both sides of train/val."""
    pairs = [
        dataclasses.replace(p, episode=f"{p.alfred_split}/pick_and_place_simple-T-{i // 3}/trial_{i:04d}")
        for i, p in enumerate(_pool())
    ]
    assert task_folder(pairs[0].episode) == "train/pick_and_place_simple-T-0"
    shared = {}
    for group_by in ("task", "episode"):
        result = make_splits(pairs, SplitConfig(sizes=SIZES, group_by=group_by), SampleConfig(), seed=0)
        splits_of = {}
        for episode, split in result.assignment.items():
            splits_of.setdefault(task_folder(episode), set()).add(split)
        shared[group_by] = sum(len(splits) > 1 for splits in splits_of.values())
        assert result.samples["val"]
    assert shared["task"] == 0 and shared["episode"] > 0


def test_group_by_scene_keeps_scenes_apart():
    pairs = _pool(scene_of=lambda i: 100 + i % 19 if i < 150 else 100 + i % 3)  # test scenes 100-102 also in train
    result = make_splits(pairs, SplitConfig(sizes=SIZES, group_by="scene"), SampleConfig(), seed=0)
    scene_of = {p.episode: p.scene for p in pairs}
    scenes = {split: {scene_of[e] for e, s in result.assignment.items() if s == split} for split in SIZES}
    assert scenes["test"] == {100, 101, 102}
    assert not scenes["train"] & scenes["val"]
    assert not (scenes["train"] | scenes["val"]) & scenes["test"]
    assert scenes["val"]
    dropped = [p.episode for p in pairs if p.alfred_split == "train" and p.scene in (100, 101, 102)]
    assert sorted(result.excluded) == sorted(dropped) and "scene" in result.excluded[dropped[0]]
    assert not set(result.excluded) & set(result.assignment)


def test_shortfall_reported_and_nothing_duplicated():
    pairs = make_pool(30, seed=2, split_of=lambda i: "train" if i < 25 else "valid_unseen", instructions=1)
    config = SampleConfig(max_positives_per_instruction=1)
    sizes = {"train": 400, "val": 10, "test": 686}
    result = make_splits(pairs, SplitConfig(sizes=sizes), config, seed=0)
    test = result.samples["test"]
    assert len(test) == 10  # 5 instructions, one positive each, as many negatives
    assert result.shortfalls["test"] == 676 and result.shortfalls["train"] > 0
    for split, samples in result.samples.items():
        assert sum(s.y for s in samples) * 2 == len(samples)
        assert result.shortfalls[split] == sizes[split] - len(samples)
    triples = Counter((s.instruction, s.target_region, s.destination_region) for s in _all_samples(result))
    assert max(triples.values()) == 1


def test_pure_function_of_inputs():
    pairs = _pool()
    config = SplitConfig(sizes=SIZES)
    first = make_splits(pairs, config, SampleConfig(), seed=11)
    again = make_splits(list(reversed(pairs)), config, SampleConfig(), seed=11)
    assert first == again
    other = make_splits(pairs, config, SampleConfig(), seed=12)
    assert other.assignment != first.assignment


def test_unlisted_sources_are_excluded():
    pairs = make_pool(20, split_of=lambda i: "train" if i < 15 else "tests_seen")
    result = make_splits(pairs, SplitConfig(sizes=SIZES), SampleConfig(), seed=0)
    assert sorted(result.excluded) == sorted(p.episode for p in pairs[15:])
    assert "tests_seen" in next(iter(result.excluded.values()))
    assert result.samples["test"] == ()


def test_config_from_recipe():
    config = parse_section(
        SplitConfig,
        {"sizes": {"train": 10, "val": 2, "test": 3}, "group_by": "scene", "test_sources": ["valid_unseen"]},
        "[split]",
    )
    assert config.sizes == {"train": 10, "val": 2, "test": 3} and config.test_sources == ("valid_unseen",)
    assert config.train_sources == ("train",)
    assert SplitConfig().sizes == {"train": 4420, "val": 642, "test": 686}
    with pytest.raises(ValueError, match="unknown key"):
        parse_section(SplitConfig, {"seed": 1}, "[split]")
    with pytest.raises(ValueError, match="group_by"):
        SplitConfig(group_by="trial")
    with pytest.raises(ValueError, match="both"):
        SplitConfig(train_sources=("train",), test_sources=("train",))
    with pytest.raises(ValueError, match="sizes"):
        SplitConfig(sizes={"train": 1, "test": 1})
