"""``alfredfc evaluate RUN --errors DIR``: one CSV row per wrong (sample, mode), rule-filled categories, the grid."""

from __future__ import annotations

import csv
import json
import shutil

import cv2
import numpy as np
import pytest
from helpers import quick_train_args, write_tiny_dataset

from alfredfc.cli import main
from alfredfc.dataset.format import load_contents
from alfredfc.inspect.errors import CATEGORIES, error_rows
from alfredfc.metrics import Prediction


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny"), seed=2)


LABEL = {"target": "y_targ", "destination": "y_dest"}


def _predict_all(samples, label: int) -> list[Prediction]:
    """Every sample predicted (label, label) in the two modes."""
    p = 0.9 if label else 0.1
    return [Prediction(s["sample_id"], s["y_targ"], s["y_dest"], s["y"], p * p, label, p, p) for s in samples]


def test_rows_per_wrong_mode_and_the_tr_rule(tiny):
    contents = load_contents(tiny)
    boxes = np.load(tiny / "regions" / "boxes.npy")
    samples = contents.samples["test"]
    rows = error_rows(contents, "test", _predict_all(samples, 1), tiny_area=40 * 40)
    # predicted (1, 1) everywhere: the errors are exactly the modes whose label is 0, all false positives
    assert [(r["sample_id"], r["mode"]) for r in rows] == [
        (s["sample_id"], mode) for s in samples for mode in LABEL if s[LABEL[mode]] == 0
    ]
    for row in rows:
        x1, y1, x2, y2 = boxes[row["candidate_region"]]
        assert row["error"] == "FP" and row["true"] == 0 and row["predicted"] == 1
        # the planted frames hold one region per class, so only TR can fire
        assert row["category"] == ("TR" if (x2 - x1) * (y2 - y1) < 40 * 40 else "")
    assert {r["category"] for r in rows} == {"TR", ""}
    baseline = [Prediction(s["sample_id"], s["y_targ"], s["y_dest"], s["y"], 0.9, 1) for s in samples]
    rows = error_rows(contents, "test", baseline)
    assert [r["sample_id"] for r in rows] == [s["sample_id"] for s in samples if s["y"] == 0]
    assert all(r["mode"] == "sample" and r["category"] == "" for r in rows)


def test_sof_rule_on_a_region_of_the_true_class(tiny, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(tiny, data)
    contents = load_contents(data)
    samples = contents.samples["test"]
    wrong = next(s for s in samples if s["y_targ"] == 0 and s["target_iou"] <= 0.3)
    start, stop = contents.sample_pairs([wrong])[0]["target_regions"]
    iou = np.load(data / "regions" / "iou.npy")
    truth = next(r for r in range(start, stop) if iou[r] >= 0.7)
    classes = np.load(data / "regions" / "classes.npy")
    classes[wrong["target_region"]] = classes[truth]  # the miss now looks like the target to the detector
    np.save(data / "regions" / "classes.npy", classes)
    rows = error_rows(contents, "test", _predict_all(samples, 1), tiny_area=0)
    sof = {(r["sample_id"], r["mode"]) for r in rows if r["category"] == "SOF"}
    assert (wrong["sample_id"], "target") in sof
    assert all(r["episode"] == wrong["episode"] for r in rows if r["category"] == "SOF")
    # a missed true target of that frame now has a same-class region beside it
    rows = error_rows(contents, "test", _predict_all(samples, 0), tiny_area=0)
    missed = [r for r in rows if r["episode"] == wrong["episode"] and r["mode"] == "target"]
    assert missed and all(r["error"] == "FN" and r["category"] == "SOF" for r in missed)


@pytest.mark.slow
def test_evaluate_errors_writes_the_grid_and_csv(built_dataset, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(quick_train_args(built_dataset, run)) == 0
    metrics = json.loads((run / "seed-0" / "metrics.json").read_text())
    capsys.readouterr()
    assert main(["evaluate", str(run), "--errors", str(tmp_path / "errors"), "--max-drawn", "6"]) == 0
    out = capsys.readouterr().out
    assert f"test accuracy {100 * metrics['test_accuracy']:.1f} %" in out and "target: " in out
    with open(tmp_path / "errors" / "seed-0" / "errors.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    confusion = metrics["test_confusion"]
    wrong_modes = sum(confusion[mode]["fp"] + confusion[mode]["fn"] for mode in ("target", "destination"))
    assert len(rows) == wrong_modes > 0
    assert all(r["true"] != r["predicted"] and r["category"] in ("", *CATEGORIES) for r in rows)
    image = cv2.imread(str(tmp_path / "errors" / "seed-0" / "errors.png"))
    tiles = min(6, len({r["sample_id"] for r in rows}))
    columns = int(np.ceil(np.sqrt(tiles)))
    assert image is not None and image.shape[1] == columns * (2 * 300 + 10 + 10)  # two 300 px frames per tile
