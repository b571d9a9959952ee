"""`alfredfc detector train`: the class file, loss going down on a synthetic root, resumption, the build reading
the trained weights. The model is shrunk (96 px input, few proposals) so each step takes about a second."""

from __future__ import annotations

import json

import pytest
import torch

from alfredfc.alfred.types import ALFRED_TYPES
from alfredfc.build.detector_weights import BACKGROUND, load_class_names, save_class_names
from alfredfc.cli import main
from alfredfc.detector import train as train_module
from alfredfc.detector.train import TrainRequest, class_names, train_detector
from alfredfc.paths import RECIPES_DIR
from alfredfc.recipe import apply_overrides, load_recipe
from conftest import build_args

TINY = {"model.min_size": 96, "model.max_size": 96, "train.box_batch_size_per_image": 32,
        "train.rpn_post_nms_top_n_train": 100, "train.batch_size": 2, "train.warmup_iterations": 1,
        "train.learning_rate": 0.001, "data.frame_stride": 1000}


def tiny_recipe(**overrides) -> dict:
    return apply_overrides(load_recipe(RECIPES_DIR / "detector-demo.toml"), {**TINY, **overrides})


def set_flags(**overrides) -> list[str]:
    return [flag for key, value in {**TINY, **overrides}.items() for flag in ("--set", f"{key}={value}")]


@pytest.fixture(scope="module")
def trained(synth_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("detector") / "run"
    assert main(["detector", "train", "--alfred-root", str(synth_root), "--out", str(out),
                 "--recipe", str(RECIPES_DIR / "detector-demo.toml"), *set_flags(**{"train.iterations": 5})]) == 0
    return out


def test_class_file_round_trips(tmp_path):
    names = class_names()
    assert names[0] == BACKGROUND and {"CounterTop", "Cabinet", "Drawer", "Shelf", "SideTable"} <= set(names)
    assert len(set(names)) == len(names) == 1 + len(ALFRED_TYPES)
    save_class_names(tmp_path / "c.txt", names)
    assert load_class_names(tmp_path / "c.txt") == names


def test_training_lowers_the_loss_and_writes_the_run(trained):
    log = [json.loads(line) for line in (trained / "log.jsonl").read_text().splitlines()]
    assert [entry["step"] for entry in log] == list(range(1, 6))
    assert sum(e["loss"] for e in log[-2:]) / 2 < log[0]["loss"]
    assert load_class_names(trained / "detector.classes.txt") == class_names()
    state = torch.load(trained / "detector.pth", weights_only=True)
    assert state["roi_heads.box_predictor.cls_score.weight"].shape == (len(class_names()), 1024)
    assert json.loads((trained / "recipe.json").read_text())["recipe"]["model"]["backbone"] == "resnet18"
    assert not (trained / "checkpoint.pt").exists()


def test_rerun_of_a_finished_run_trains_nothing(trained, synth_root, capsys):
    assert main(["detector", "train", "--alfred-root", str(synth_root), "--out", str(trained),
                 "--recipe", str(RECIPES_DIR / "detector-demo.toml"), *set_flags(**{"train.iterations": 5})]) == 0
    assert "already trained" in capsys.readouterr().out


def test_another_recipe_in_the_same_folder_is_refused(trained, synth_root, capsys):
    assert main(["detector", "train", "--alfred-root", str(synth_root), "--out", str(trained),
                 "--recipe", str(RECIPES_DIR / "detector-demo.toml"), *set_flags(**{"train.iterations": 6})]) == 1
    assert "--force" in capsys.readouterr().err


def test_an_interrupted_run_resumes_where_its_checkpoint_left_off(synth_root, tmp_path, monkeypatch):
    recipe = tiny_recipe(**{"train.iterations": 3, "train.checkpoint_every": 2, "train.batch_size": 1})
    straight = train_detector(TrainRequest(synth_root, tmp_path / "straight", recipe, progress=False))

    calls = {"n": 0}
    real_frame_targets = train_module.frame_targets

    def interrupted_after_two_steps(*args):
        calls["n"] += 1
        if calls["n"] > 2:  # the third step (one frame per step) dies after the step-2 checkpoint
            raise KeyboardInterrupt
        return real_frame_targets(*args)

    monkeypatch.setattr(train_module, "frame_targets", interrupted_after_two_steps)
    with pytest.raises(KeyboardInterrupt):
        train_detector(TrainRequest(synth_root, tmp_path / "resumed", recipe, progress=False))
    assert (tmp_path / "resumed" / "checkpoint.pt").is_file()
    monkeypatch.setattr(train_module, "frame_targets", real_frame_targets)
    resumed = train_detector(TrainRequest(synth_root, tmp_path / "resumed", recipe, progress=False))

    assert resumed.resumed_at == 2 and resumed.steps == straight.steps == 3
    a = [json.loads(line)["loss"] for line in (tmp_path / "straight" / "log.jsonl").read_text().splitlines()]
    b = [json.loads(line)["loss"] for line in (tmp_path / "resumed" / "log.jsonl").read_text().splitlines()]
    assert b == pytest.approx(a, rel=1e-4)


def test_start_weights_of_another_backbone_are_refused(trained, synth_root, tmp_path, capsys):
    assert main(["detector", "train", "--alfred-root", str(synth_root), "--out", str(tmp_path / "r50"),
                 "--weights", str(trained / "detector.pth"), "--backbone", "resnet34",
                 *set_flags(**{"train.iterations": 1})]) == 1
    assert "does not fit" in capsys.readouterr().err


def test_build_reads_the_trained_weights_and_reports_recall(trained, synth_root, tmp_path, capsys):
    out = tmp_path / "built"
    assert main(build_args(synth_root, out, "--detector", "fasterrcnn_resnet50_fpn", "--detector-weights",
                           str(trained / "detector.pth"), "--set", "detector.random_init=false",
                           "--set", 'detector.backbone="resnet18"', "--set", "detector.min_size=96",
                           "--set", "detector.max_size=96", "--limit", "4")) == 0
    assert "ground truth found at IoU >= positive threshold" in capsys.readouterr().out
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["detector"]["backbone"] == "resnet18"
    assert manifest["detector"]["weights_source"] == "file" and manifest["detector"]["num_classes"] == 114
    assert set(manifest["recall_at_positive_iou"]) == {"target", "destination"}
