"""`alfredfc demo`, the README's main job: a synthetic root and its dataset; with --trained-detector, a detector
trained on a second root (here a 3-step one at 96 px, from a recipe on top of recipes/detector-demo.toml)."""

from __future__ import annotations

import json

import pytest

from alfredfc.cli import main
from alfredfc.paths import RECIPES_DIR

SMALL = [
    "--episodes",
    "4",
    "--set",
    "split.sizes.train=20",
    "--set",
    "split.sizes.val=4",
    "--set",
    "split.sizes.test=8",
]


@pytest.mark.slow
def test_demo_synthesises_a_root_builds_it_and_a_rerun_reuses_both(tmp_path, capsys):
    out = tmp_path / "demo-out"
    assert main(["demo", "--out", str(out), *SMALL]) == 0
    printed = capsys.readouterr().out
    assert "synthetic ALFRED root" in printed and f"dataset: {out / 'alfred-fc'}" in printed
    manifest = json.loads((out / "alfred-fc" / "manifest.json").read_text())
    assert manifest["recipe"]["regions"]["source"] == "oracle"
    assert len(list((out / "alfred" / "full_2.1.0").glob("*/*/*/traj_data.json"))) == 4

    before = (out / "alfred-fc" / "manifest.json").read_bytes()
    assert main(["demo", "--out", str(out), *SMALL]) == 0
    assert "synthetic ALFRED root" not in capsys.readouterr().out  # the root is kept, the build found finished
    assert (out / "alfred-fc" / "manifest.json").read_bytes() == before


@pytest.mark.slow
def test_demo_with_a_trained_detector_trains_it_once_and_builds_from_its_weights(tmp_path, capsys):
    recipe = tmp_path / "tiny-detector.toml"
    recipe.write_text(
        f"base = {json.dumps(str(RECIPES_DIR / 'detector-demo.toml'))}\n"
        "[data]\nframe_stride = 1000\n[model]\nmin_size = 96\nmax_size = 96\n"
        "[train]\niterations = 3\nwarmup_iterations = 1\nrpn_post_nms_top_n_train = 100\n"
    )
    out = tmp_path / "demo-out"
    args = ["demo", "--out", str(out), "--trained-detector", "--detector-recipe", str(recipe), *SMALL]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "synthetic ALFRED root for the detector" in printed and "(3 steps" in printed
    manifest = json.loads((out / "alfred-fc-trained-detector" / "manifest.json").read_text())
    detector = manifest["detector"]
    assert detector["weights_source"] == "file" and detector["weights_path"] == str(out / "detector" / "detector.pth")
    assert detector["backbone"] == "resnet18" and detector["min_size"] == 96
    assert detector["score_threshold"] == 0.01 and detector["rpn_post_nms_top_n"] == 300
    assert set(manifest["recall_at_positive_iou"]) == {"target", "destination"}

    weights_written = (out / "detector" / "detector.pth").stat().st_mtime_ns
    assert main(args) == 0  # cached: neither the root nor the detector is made again
    printed = capsys.readouterr().out
    assert "synthetic ALFRED root" not in printed and "(3 steps" in printed
    assert (out / "detector" / "detector.pth").stat().st_mtime_ns == weights_written
