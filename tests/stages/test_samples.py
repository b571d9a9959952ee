"""Sampling within one split: balance, thresholds, truthful negatives, no repeats, evenness, determinism."""

import json
from collections import Counter

import numpy as np
import pytest
from helpers import build_args, make_pool

from alfredfc.cli import main
from alfredfc.dataset.format import load_region_array
from alfredfc.dataset.io import read_jsonl
from alfredfc.recipe import parse_section
from alfredfc.recipe.build import SampleConfig
from alfredfc.stages.samples import PairCandidates, make_samples, sample_capacity


def _make(pairs, size, seed=0, config=SampleConfig(), split="train"):
    return make_samples(pairs, split, size, config, np.random.default_rng(seed))


def _iou_lookup(pairs):
    lookup = {}
    for pair in pairs:
        lookup.update(zip(pair.target_rows.tolist(), pair.target_ious.tolist()))
        lookup.update(zip(pair.destination_rows.tolist(), pair.destination_ious.tolist()))
    return lookup


def test_balanced_and_full_size():
    samples = _make(make_pool(60), 300)
    assert len(samples) == 300
    assert sum(s.y for s in samples) == 150
    assert [s.sample_id for s in samples] == sorted(s.sample_id for s in samples)


def check_labels(pairs, samples, config: SampleConfig):
    """Every sample's labels against its IoUs, kind and types under ``config``; the per-kind counts."""
    by_episode = {p.episode: p for p in pairs}
    ious = _iou_lookup(pairs)
    seen = Counter()
    for s in samples:
        assert s.target_iou == pytest.approx(ious[s.target_region])
        assert s.destination_iou == pytest.approx(ious[s.destination_region])
        for iou in (s.target_iou, s.destination_iou):
            assert iou >= 0.7 or iou <= 0.3  # the unused band never appears
        assert s.y == (s.y_targ and s.y_dest)
        image_pair = by_episode[s.episode]
        assert s.target_region in image_pair.target_rows and s.destination_region in image_pair.destination_rows
        regions = (int(s.target_iou >= 0.7), int(s.destination_iou >= 0.7))
        if s.negative_kind == "none":
            assert s.instruction_episode == s.episode and s.y == 1 and regions == (1, 1)
        elif s.negative_kind == "region":
            assert s.instruction_episode == s.episode and (s.y_targ, s.y_dest) == regions
            assert regions in config.region_sides()
        else:
            other = by_episode[s.instruction_episode]
            assert dict(other.instructions)[s.repeat_idx] == s.instruction and s.y == 0
            same = (other.object_type == image_pair.object_type, other.receptacle_type == image_pair.receptacle_type)
            assert same != (True, True)  # the same type pair would make the sample a positive
            if config.instruction_partners == "disjoint-types":
                assert same == (False, False)
            # label truth: a true region keeps its 1 where the swapped instruction names the same type
            assert (s.y_targ, s.y_dest) == (int(regions[0] and same[0]), int(regions[1] and same[1]))
            assert regions == (1, 1) if s.negative_kind == "instruction" else regions in config.region_sides()
            seen["half-true"] += s.y_targ + s.y_dest > 0
        seen[s.negative_kind, regions] += 1
    return seen


def test_labels_follow_thresholds_kinds_and_types():
    """Default: every negative is wrong in both modes (0, 0), truthfully per side: a region negative takes two clear
    misses, a swapped instruction names neither type; each mode is 50/50 and destination misses at least a third."""
    pairs = make_pool(60)
    for size in (300, 301, 302, 304):
        samples = _make(pairs, size)
        seen = check_labels(pairs, samples, SampleConfig())
        negatives = [s for s in samples if not s.y]
        assert {(s.y_targ, s.y_dest) for s in negatives} == {(0, 0)} and seen["half-true"] == 0
        assert seen["region", (0, 0)] > 0 and seen["both", (0, 0)] > 0 and seen["instruction", (1, 1)] > 0
        assert sum(s.y_targ for s in samples) == sum(s.y_dest for s in samples) == len(samples) - len(negatives)
        assert 3 * sum(s.destination_iou <= 0.3 for s in samples) >= len(samples)


def test_region_side_and_instruction_partner_options():
    """Today's earlier options ("ours") stay: one clear miss on a named side, partners of another type pair."""
    pairs = make_pool(60)
    target = SampleConfig(region_negative="target", instruction_partners="other-type-pair")
    seen = check_labels(pairs, _make(pairs, 300, config=target), target)
    assert seen["region", (0, 1)] > 0 and seen["region", (1, 0)] == 0 and seen["both", (1, 0)] == 0
    assert seen["half-true"] > 0  # some swapped instructions name the image pair's object or receptacle type
    either = SampleConfig(region_negative="either")
    seen = check_labels(pairs, _make(pairs, 300, config=either), either)
    assert seen["region", (0, 1)] > 0 and seen["region", (1, 0)] > 0 and seen["half-true"] == 0
    destination = SampleConfig(region_negative="destination")
    seen = check_labels(pairs, _make(pairs, 300, config=destination), destination)
    assert seen["region", (1, 0)] > 0 and seen["region", (0, 1)] == 0
    # a build is read with the rules its manifest records; one recorded before these keys existed by the earliest
    assert SampleConfig.of_build({}).region_sides() == ((0, 1), (1, 0))
    assert SampleConfig.of_build({}).instruction_partners == "disjoint-types"
    assert SampleConfig.of_build({"region_negative": "target"}).region_sides() == ((0, 1),)
    assert SampleConfig.of_build({"region_negative": "both-candidates"}) == SampleConfig()
    with pytest.raises(ValueError, match="region_negative"):
        SampleConfig(region_negative="receptacle")
    with pytest.raises(ValueError, match="instruction_partners"):
        SampleConfig(instruction_partners="anything")


def test_negative_kinds_in_proportion():
    kinds = Counter(s.negative_kind for s in _make(make_pool(200), 1800) if not s.y)
    assert kinds == {"region": 300, "instruction": 300, "both": 300}  # each in turn, none used up here
    weighted = SampleConfig(negative_kinds={"region": 2.0, "instruction": 1.0})
    kinds = Counter(s.negative_kind for s in _make(make_pool(200), 600, config=weighted) if not s.y)
    assert kinds == {"region": 200, "instruction": 100}
    only_region = SampleConfig(negative_kinds={"region": 1.0})
    assert {s.negative_kind for s in _make(make_pool(30), 100, config=only_region) if not s.y} == {"region"}


def test_no_triple_twice_and_spread_evenly_over_instructions():
    samples = _make(make_pool(50), 400)  # 150 instructions: each used 2 or 3 times
    triples = Counter((s.instruction, s.target_region, s.destination_region) for s in samples)
    assert max(triples.values()) == 1
    assert len({s.sample_id for s in samples}) == len(samples)
    per_instruction = Counter((s.instruction_episode, s.repeat_idx) for s in samples)
    assert len(per_instruction) == 150
    assert max(per_instruction.values()) - min(per_instruction.values()) <= 1


def test_deterministic_for_a_seed_and_ids_independent_of_split():
    pairs = make_pool(40)
    first = _make(pairs, 200, seed=5)
    assert first == _make(list(reversed(pairs)), 200, seed=5)
    assert first != _make(pairs, 200, seed=6)
    as_val = _make(pairs, 200, seed=5, split="val")
    assert [s.sample_id for s in as_val] == [s.sample_id for s in first]
    assert {s.split for s in as_val} == {"val"}


def test_small_pool_gives_fewer_balanced_samples_without_repeats():
    config = SampleConfig(max_positives_per_instruction=1)
    pairs = make_pool(4, instructions=1)
    samples = _make(pairs, 1000, config=config)
    assert sum(s.y for s in samples) == 4  # one positive per instruction
    assert len(samples) == 8  # and as many negatives
    assert len({(s.instruction, s.target_region, s.destination_region) for s in samples}) == 8
    assert sum(sample_capacity(p, config) for p in pairs) == 8


def test_pairs_without_positive_regions_make_nothing():
    pairs = make_pool(6)
    no_hits = [PairCandidates(**{**vars(p), "target_ious": np.minimum(p.target_ious, 0.5)}) for p in pairs]
    assert _make(no_hits, 100) == ()
    assert sample_capacity(no_hits[0], SampleConfig()) == 0


def test_config_from_recipe_and_validation():
    config = parse_section(
        SampleConfig, {"positive_iou": 0.75, "negative_kinds": {"region": 1, "both": 1}}, "[samples]"
    )
    assert config.positive_iou == 0.75 and config.negative_kinds == {"region": 1.0, "both": 1.0}
    assert config.negative_iou == 0.3 and config.balance_ratio == 1.0
    with pytest.raises(ValueError, match="unknown key"):
        parse_section(SampleConfig, {"positive": 0.7}, "[samples]")
    with pytest.raises(ValueError, match="negative_kinds"):
        SampleConfig(negative_kinds={"caption": 1.0})
    with pytest.raises(ValueError, match="negative_iou"):
        SampleConfig(positive_iou=0.3, negative_iou=0.5)
    with pytest.raises(ValueError, match="same length"):
        PairCandidates(
            0, "e", "train", 1, "Apple", "Desk", ((0, "x"),), np.arange(3), np.zeros(2), np.arange(1), np.zeros(1)
        )


def _with_areas(pairs, seed=0):
    """``pairs`` with a random box area per region (10 to 10,000 px, log-uniform)."""
    rng = np.random.default_rng(seed)
    return [
        PairCandidates(
            **{
                **vars(p),
                "target_areas": np.exp(rng.uniform(np.log(10), np.log(1e4), len(p.target_rows))),
                "destination_areas": np.exp(rng.uniform(np.log(10), np.log(1e4), len(p.destination_rows))),
            }
        )
        for p in pairs
    ]


def _miss_ranks(pairs, samples):
    """Per region/both negative: the rank, by distance in log area from the frame's true region, of its target and
    destination clear misses among that frame's clear misses (0: the nearest)."""
    where = {}
    for p in pairs:
        for frame in ("target", "destination"):
            rows, ious, areas = (getattr(p, f"{frame}_{name}") for name in ("rows", "ious", "areas"))
            truth = areas[np.argmax(np.where(ious >= 0.7, ious, -1))]
            misses = sorted((abs(np.log(a / truth)), int(r)) for r, a, v in zip(rows, areas, ious) if v <= 0.3)
            where.update({row: rank for rank, (_, row) in enumerate(misses)})
    negatives = [s for s in samples if s.negative_kind in ("region", "both")]
    return [(where[s.target_region], where[s.destination_region]) for s in negatives]


def test_area_matched_clear_misses_come_nearest_in_area_first():
    """Each (instruction, image pair) takes its nearest clear misses first; at random they are far more spread."""
    pairs = _with_areas(make_pool(40))
    matched = SampleConfig(clear_miss="area-matched")
    samples = _make(pairs, 400, config=matched)
    check_labels(pairs, samples, matched)
    groups: dict = {}
    for s, ranks in zip([s for s in samples if s.negative_kind in ("region", "both")], _miss_ranks(pairs, samples)):
        groups.setdefault((s.instruction, s.episode), []).append(ranks)
    assert groups and all((0, 0) in ranks for ranks in groups.values())  # the first draw is the nearest pair
    # k draws of a group never reach past its k nearest clear misses on either side
    assert all(max(max(r) for r in ranks) < len(ranks) for ranks in groups.values())
    spread = [max(r) for ranks in groups.values() for r in ranks]
    at_random = _miss_ranks(pairs, _make(pairs, 400))
    assert np.mean([max(r) for r in at_random]) > 2 * np.mean(spread)


def test_area_matched_needs_box_areas_and_the_key_is_checked():
    with pytest.raises(ValueError, match=r"pair 0 \(.*\): clear_miss = 'area-matched' needs box areas"):
        _make(make_pool(3), 20, config=SampleConfig(clear_miss="area-matched"))
    with pytest.raises(ValueError, match="samples.clear_miss"):
        SampleConfig(clear_miss="nearest")
    pair = make_pool(1)[0]
    with pytest.raises(ValueError, match="destination_areas"):
        PairCandidates(**{**vars(pair), "destination_areas": np.ones(len(pair.destination_rows) + 1)})
    assert _make(_with_areas(make_pool(20)), 100) == _make(make_pool(20), 100)  # areas change nothing at random


@pytest.mark.slow
def test_a_build_with_area_matched_clear_misses_validates(built_dataset, synth_root, tmp_path):
    """Through the CLI: the recipe key reaches the sampler, the manifest records it, validate passes, `split` with
    the build's seed redraws the same samples, and the clear-miss candidates are nearer the true region's area than
    the default build's."""
    out = tmp_path / "matched"
    assert main(build_args(synth_root, out, "--set", 'samples.clear_miss="area-matched"')) == 0
    recipe = json.loads((out / "manifest.json").read_text())["recipe"]
    assert recipe["samples"]["clear_miss"] == "area-matched"
    assert main(["validate", str(out)]) == 0
    built = {split: (out / f"samples/{split}.jsonl").read_bytes() for split in ("train", "val", "test")}
    assert main(["split", str(out), "--seed", str(recipe["seed"])]) == 0  # the build's seed: the same samples
    assert {split: (out / f"samples/{split}.jsonl").read_bytes() for split in built} == built

    def mean_miss_distance(root):
        geometry, iou = load_region_array(root, "geometry"), load_region_array(root, "iou")
        pairs = {p["episode"]: p for p in read_jsonl(root / "pairs.jsonl")}
        distances = []
        for split in ("train", "val", "test"):
            for s in read_jsonl(root / f"samples/{split}.jsonl"):
                if s["negative_kind"] in ("region", "both"):
                    start, stop = pairs[s["episode"]]["target_regions"]
                    truth = geometry[start + int(np.argmax(iou[start:stop])), 6]
                    distances.append(abs(np.log(geometry[s["target_region"], 6] / truth)))
        return np.mean(distances)

    assert mean_miss_distance(out) < mean_miss_distance(built_dataset)
