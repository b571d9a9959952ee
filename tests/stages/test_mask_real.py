"""The estimated placed-object mask on real AI2-THOR frames: the vendored sample (every machine) and every
placement of ../shared/alfred-real-pixels (where it is beside the checkout), scored against the true masks.

Floors are the figures measured with `python bench/bench_mask.py` (docs/results.md, "Placed-object masks") less a
margin of 0.05 IoU, so a change that makes the masking worse on real frames fails here.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import FIXTURES, SHARED, needs_shared

from alfredfc.cli import main
from alfredfc.dataset.io import read_jsonl
from alfredfc.paths import DEFAULT_RECIPE, RECIPES_DIR
from alfredfc.recipe import load_recipe
from alfredfc.recipe.build import BuildRecipe

FIXTURE = FIXTURES / "alfred-real-frames"
SHARED_REAL = SHARED / "alfred-real-pixels"
TASK_TYPES = '["pick_two_obj_and_place","pick_heat_then_place_in_recep","pick_clean_then_place_in_recep"]'
MARGIN = 0.05
MEASURED_IOU = {  # estimated-mask IoU per vendored placement, measured by bench_mask (confidence >= 0.75: kept)
    "TomatoSliced->SinkBasin (put 55)": 0.807,
    "SprayBottle->CounterTop (put 45)": 0.713,
    "Plate->Fridge (put 62)": 0.852,
}
REJECTED = "Knife->SinkBasin (put 17)"  # IoU 0.356, confidence 0.56: a wrong mask the default must not keep


def _bench():
    spec = importlib.util.spec_from_file_location("bench_mask", RECIPES_DIR.parent / "bench" / "bench_mask.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MIN_CONFIDENCE = load_recipe(DEFAULT_RECIPE, BuildRecipe).mask.min_confidence


def _by_placement(rows: list[dict]) -> dict[str, dict]:
    return {row["name"].split(" ", 1)[1]: row for row in rows}


def test_vendored_real_placements_hold_their_measured_iou_and_the_wrong_one_is_uncertain():
    rows = _by_placement(_bench().real_rows(FIXTURE))
    assert set(rows) == set(MEASURED_IOU) | {REJECTED}
    for name, measured in MEASURED_IOU.items():
        row = rows[name]
        assert row["confidence"] >= MIN_CONFIDENCE, name
        assert row["iou"] >= measured - MARGIN, name
        assert row["visible"] <= 0.5, name  # the placed object is gone from the destination image
    knife = rows[REJECTED]
    assert knife["visible"] > 0.5 and knife["confidence"] < MIN_CONFIDENCE


@needs_shared("alfred-real-pixels")
def test_every_real_placement_kept_or_rejected_as_measured():
    """7 placements: 6 kept at mean IoU 0.849 (measured), 1 rejected as uncertain; replay masks exact, the first
    pick-two placement's by its type (the replay keys its colour to the second bottle's id)."""
    rows = _bench().real_rows(SHARED_REAL)
    kept = [row for row in rows if row["found"] and row["confidence"] >= MIN_CONFIDENCE]
    assert len(rows) == 7 and len(kept) >= 6
    assert np.mean([row["iou"] for row in kept]) >= 0.849 - MARGIN
    assert not [row["name"] for row in kept if row["visible"] > 0.5]
    replayed = [row["replay_iou"] for row in rows if row["replay_iou"] is not None]
    assert len(replayed) == 7 and all(value == 1.0 for value in replayed)
    assert [row["replay_by"] for row in rows if row["replay_error"] == "mask_not_found"] == ["type"]


def _build(root: Path, out: Path, *extra: str) -> int:
    """The real CLI on real frames: the estimated path (no replay files), a seeded random-init detector."""
    return main(
        [
            "build",
            "--alfred-root",
            str(root),
            "--out",
            str(out),
            "--recipe",
            str(RECIPES_DIR / "demo.toml"),
            "--set",
            "regions.source=fasterrcnn_resnet50_fpn",
            "--set",
            f"source.task_types={TASK_TYPES}",
            "--set",
            "detector.min_size=128",
            "--set",
            "detector.max_size=128",
            "--set",
            "split.sizes.train=2",
            "--set",
            "split.sizes.val=1",
            "--set",
            "split.sizes.test=1",
            *extra,
        ]
    )


def _truth(episode: str) -> np.ndarray:
    truth = json.loads((FIXTURE / "realpix_truth" / "truth.json").read_text())
    entry = next(e for e in truth["episodes"] if e["episode"] == episode)
    put = entry["puts"][-1]  # the pair the build takes is the episode's last placement of its target
    return cv2.imread(str(FIXTURE / "realpix_truth" / put["truth_mask"]), cv2.IMREAD_GRAYSCALE) > 127


@pytest.fixture(scope="module")
def real_build(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("real") / "out"
    assert _build(FIXTURE, out) == 0
    return out


@pytest.mark.slow
def test_build_on_real_frames_records_confidence_and_masks_the_placed_object(real_build, capsys):
    pairs = read_jsonl(real_build / "pairs.jsonl")
    assert len(pairs) == 3
    for pair in pairs:
        assert pair["mask_method"] == "estimated" and not pair["mask_uncertain"]
        assert MIN_CONFIDENCE <= pair["mask_confidence"] <= 1.0
        destination = cv2.imread(str(real_build / pair["images"]["destination"]))
        filled = (destination == 0).all(axis=2)
        truth = _truth(pair["episode"])
        assert (filled & truth).sum() / (filled | truth).sum() >= min(MEASURED_IOU.values()) - MARGIN
    assert main(["validate", str(real_build)]) == 0
    assert main(["stats", str(real_build)]) == 0
    assert "masks: replay 0, estimated 3 (confidence min 0.82" in capsys.readouterr().out


@pytest.mark.slow
def test_a_higher_threshold_rejects_at_stage_mask_with_the_score(tmp_path, capsys):
    out = tmp_path / "out"
    assert _build(FIXTURE, out, "--set", "mask.min_confidence=0.9") == 0
    assert "1 rejected as mask_uncertain" in capsys.readouterr().out
    rejects = [r for r in read_jsonl(out / "rejects.jsonl") if r["stage"] == "mask"]
    assert len(rejects) == 1 and rejects[0]["reason"] == "mask_uncertain"
    assert "SprayBottle" in rejects[0]["episode"] and 0.75 < rejects[0]["mask_confidence"] < 0.9
    assert len(read_jsonl(out / "pairs.jsonl")) == 2
    assert main(["validate", str(out)]) == 0


@pytest.mark.slow
def test_keep_flags_the_uncertain_pair_and_validate_checks_the_flag(tmp_path, capsys):
    out = tmp_path / "out"
    assert _build(FIXTURE, out, "--set", "mask.min_confidence=0.9", "--set", "mask.uncertain=keep") == 0
    pairs = read_jsonl(out / "pairs.jsonl")
    assert len(pairs) == 3 and sum(pair["mask_uncertain"] for pair in pairs) == 1
    assert main(["validate", str(out)]) == 0
    capsys.readouterr()
    lines = (out / "pairs.jsonl").read_text().splitlines()
    tampered = [json.loads(line) for line in lines]
    for pair in tampered:
        pair["mask_uncertain"] = False
    (out / "pairs.jsonl").write_text("".join(json.dumps(pair) + "\n" for pair in tampered))
    assert main(["validate", str(out)]) != 0
    assert "mask_uncertain False disagrees with mask_confidence" in capsys.readouterr().err


def test_an_unknown_uncertain_policy_is_a_clear_error(tmp_path, capsys):
    assert _build(FIXTURE, tmp_path / "out", "--set", "mask.uncertain=drop") != 0
    assert "mask.uncertain must be one of ('reject', 'keep'), got 'drop'" in capsys.readouterr().err


@pytest.mark.slow
@needs_shared("alfred-real-pixels")
def test_replay_files_beside_real_frames_give_replay_masks(tmp_path):
    """With ALFRED's replay outputs (here from the shared real trials) the build's mask is exact, for all 4 pairs: the
    first pick-two placement too (its bottle's colour is keyed to the other bottle's id; found by type, issue 32)."""
    root = tmp_path / "root"
    shutil.copytree(SHARED_REAL / "full_2.1.0", root / "full_2.1.0")
    out = tmp_path / "out"
    assert _build(root, out) == 0
    pairs = read_jsonl(out / "pairs.jsonl")
    assert len(pairs) == 4 and all(p["mask_method"] == "replay" and p["mask_confidence"] == 1.0 for p in pairs)
    assert sorted(p["placement"] for p in pairs if "pick_two" in p["episode"]) == [0, 1]
