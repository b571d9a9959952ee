"""`alfredfc detector eval`: the recall rule, COCO mAP against known boxes, and the per-split figures on a
synthetic root whose pairs are known (from the generator's own summary)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from alfredfc.cli import main
from alfredfc.detector.dataset import detection_frames, frame_targets, usable_scans
from alfredfc.detector.evaluate import coco_stats, found_at_iou
from alfredfc.detector.train import class_names
from alfredfc.errors import DetectionDataError
from alfredfc.recipe.classes import save_class_names
from alfredfc.synth import generate_root


def test_found_at_iou_is_the_builds_rule():
    truth = [10, 10, 110, 110]
    assert found_at_iou(np.array([[0, 0, 5, 5], [10, 10, 110, 110]]), truth, 0.7)
    assert not found_at_iou(np.array([[10, 10, 110, 70]]), truth, 0.7)  # IoU 0.6
    assert found_at_iou(np.array([[10, 10, 110, 90]]), truth, 0.7)  # IoU 0.8
    assert not found_at_iou(np.zeros((0, 4)), truth, 0.7)


@pytest.fixture(scope="module")
def truths(synth_root):
    scans = usable_scans(synth_root, ("train", "valid_seen", "valid_unseen"), ("pick_and_place_simple",))
    frames = detection_frames(scans, frame_stride=1000)[:12]
    return [frame_targets(frame, class_names(), 16) for frame in frames]


def test_coco_map_of_the_true_boxes_is_one_and_of_shifted_boxes_is_lower(truths):
    assert sum(len(t.boxes) for t in truths) > 12
    perfect = [(t.boxes, t.labels, np.ones(len(t.boxes))) for t in truths]
    stats = coco_stats(truths, perfect, len(class_names()))
    assert stats["AP"] == pytest.approx(1.0) and stats["AP50"] == pytest.approx(1.0)
    grown = [
        np.concatenate([t.boxes[:, :2], t.boxes[:, 2:] + 0.6 * (t.boxes[:, 2:] - t.boxes[:, :2])], axis=1)
        for t in truths
    ]  # IoU 1/1.6^2 = 0.39 with its own box
    shifted = [(boxes, t.labels, np.ones(len(t.boxes))) for boxes, t in zip(grown, truths)]
    stats = coco_stats(truths, shifted, len(class_names()))
    assert stats["AP50"] < 0.5 and stats["AP"] < 0.5
    wrong_class = [(t.boxes, (t.labels % (len(class_names()) - 1)) + 1, np.ones(len(t.boxes))) for t in truths]
    assert coco_stats(truths, wrong_class, len(class_names()))["AP"] < 0.1


def test_eval_cli_needs_replayed_frames_and_names_the_root(tmp_path, capsys):
    root = tmp_path / "plain"
    generate_root(root, episodes=2, seed=3, replay_masks=False)
    save_class_names(tmp_path / "w.classes.txt", class_names())
    with pytest.raises(DetectionDataError, match="no replayed frames"):
        detection_frames(usable_scans(root, ("train", "valid_seen", "valid_unseen"), ("pick_and_place_simple",)), 1)
    assert main(["detector", "eval", "--alfred-root", str(root), "--weights", str(tmp_path / "w.pth")]) == 1
    assert "w.pth" in capsys.readouterr().err


@pytest.mark.slow
def test_eval_cli_counts_every_pair_and_writes_the_figures(synth_root, tmp_path, capsys):
    from alfredfc.detector.train import TrainRequest, train_detector
    from alfredfc.paths import RECIPES_DIR
    from alfredfc.recipe import apply_overrides, load_recipe
    from alfredfc.recipe.detector import DetectorTrainRecipe

    recipe = apply_overrides(
        load_recipe(RECIPES_DIR / "detector-demo.toml", DetectorTrainRecipe),
        {
            "model.min_size": 96,
            "model.max_size": 96,
            "train.iterations": 1,
            "train.batch_size": 1,
            "train.box_batch_size_per_image": 32,
            "train.rpn_post_nms_top_n_train": 100,
            "data.frame_stride": 1000,
            "data.alfred_splits": ["valid_unseen"],
        },
    )
    summary = train_detector(TrainRequest(synth_root, tmp_path / "run", recipe, progress=False))
    assert (
        main(
            [
                "detector",
                "eval",
                "--alfred-root",
                str(synth_root),
                "--weights",
                str(summary.weights),
                "--splits",
                "valid_unseen",
                "--frame-stride",
                "1000",
                "--json",
                str(tmp_path / "eval.json"),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "COCO bbox on" in out and "valid_unseen" in out and "ground truth found at IoU >= 0.7" in out
    figures = json.loads((tmp_path / "eval.json").read_text())
    scans = usable_scans(synth_root, ("valid_unseen",), ("pick_and_place_simple",))
    assert figures["recall"]["valid_unseen"]["pairs"] == len(scans) > 0 and set(figures["recall"]) == {"valid_unseen"}
    assert 0.0 <= figures["recall"]["valid_unseen"]["target"] <= 1.0 and figures["positive_iou"] == 0.7
    assert figures["frames"] == len(detection_frames(scans, 1000)) and set(figures["coco"]) >= {"AP", "AP50"}
