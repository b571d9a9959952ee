"""A build whose regions come from a detector trained here gives positive samples (target and destination found).

The detector is trained for a few dozen steps on the two pair frames of each of 4 episodes and the build runs on the
same root: it overfits on purpose, which is enough to show that trained weights, not the oracle, yield regions at
IoU >= 0.7 for both boxes. How well a detector generalises to an unseen root is `detector eval`'s job (README)."""

from __future__ import annotations

import json

from alfredfc.cli import main
from alfredfc.paths import RECIPES_DIR
from alfredfc.synth import generate_root
from conftest import build_args

OVERFIT = {"model.min_size": 128, "model.max_size": 128, "data.frame_stride": 1000, "train.iterations": 100,
           "train.batch_size": 2, "train.warmup_iterations": 10, "train.learning_rate": 0.001,
           "train.horizontal_flip": "false"}


def test_a_build_with_trained_weights_has_target_and_destination_positives(tmp_path, capsys):
    root = tmp_path / "alfred"
    generate_root(root, episodes=2, seed=11, replay_masks=True, splits={"train": 1.0})
    settings = [flag for key, value in OVERFIT.items() for flag in ("--set", f"{key}={value}")]
    assert main(["detector", "train", "--alfred-root", str(root), "--out", str(tmp_path / "det"),
                 "--recipe", str(RECIPES_DIR / "detector-demo.toml"), *settings]) == 0
    out = tmp_path / "built"
    assert main(build_args(root, out, "--detector", "fasterrcnn_resnet50_fpn",
                           "--detector-weights", str(tmp_path / "det" / "detector.pth"),
                           "--set", "detector.random_init=false", "--set", 'detector.backbone="resnet18"',
                           "--set", "detector.min_size=128", "--set", "detector.max_size=128",
                           "--set", "detector.score_threshold=0.001")) == 0
    capsys.readouterr()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["detector"]["weights_source"] == "file"
    assert manifest["recall_at_positive_iou"]["target"] > 0 and manifest["recall_at_positive_iou"]["destination"] > 0
    samples = [json.loads(line) for path in sorted((out / "samples").glob("*.jsonl"))
               for line in path.read_text().splitlines()]
    positives = [s for s in samples if s["y"] == 1]
    assert positives and all(s["y_targ"] == s["y_dest"] == 1 for s in positives)
    assert all(s["target_iou"] >= 0.7 and s["destination_iou"] >= 0.7 for s in positives)
