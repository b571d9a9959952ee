"""Region features for checks (regions.features: type-embedding, zeros) and the blind control (model.blind)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from helpers import TINY_TRAIN_FLAGS, build_args, quick_train_args, write_tiny_dataset

from alfredfc.cli import main
from alfredfc.dataset.format import FEATURE_DIM, load_region_array
from alfredfc.dataset.io import read_jsonl
from alfredfc.dataset.items import frame_regions
from alfredfc.errors import RecipeError
from alfredfc.model.config import ModelConfig
from alfredfc.model.inputs import Regions
from alfredfc.model.layers import RegionEmbedder
from alfredfc.recipe import apply_overrides
from alfredfc.recipe.build import BuildRecipe, RegionsConfig
from alfredfc.stages.features import region_features, type_vector


def _frame(n: int):
    boxes = np.tile(np.array([[10, 10, 50, 60]], np.float32), (n, 1))
    return frame_regions((300, 300, 3), boxes, np.ones(n), np.zeros(n), np.full((n, FEATURE_DIM), 7.0))


def test_type_embedding_names_the_type_and_its_noise_has_the_asked_scale():
    exact = region_features(_frame(3), ["Mug", "Mug", "Apple"], RegionsConfig(features="type-embedding"), "e t")
    assert np.array_equal(exact.features[0], exact.features[1]) and np.array_equal(
        exact.features[0], type_vector("Mug")
    )
    assert not np.allclose(exact.features[0], exact.features[2])
    assert abs(float(type_vector("Mug").std()) - 1.0) < 0.1  # the scale the noise is given in
    noisy = RegionsConfig(features="type-embedding", feature_noise=0.5)
    regions = region_features(_frame(400), ["Mug"] * 400, noisy, "episode target")
    noise = regions.features - type_vector("Mug")
    assert abs(float(noise.std()) - 0.5) < 0.01 and abs(float(noise.mean())) < 0.01  # 409,600 draws
    again = region_features(_frame(400), ["Mug"] * 400, noisy, "episode target")
    other = region_features(_frame(400), ["Mug"] * 400, noisy, "episode destination")
    assert np.array_equal(regions.features, again.features) and not np.allclose(regions.features, other.features)
    assert np.array_equal(regions.geometry, _frame(400).geometry) and regions.features.dtype == np.float32


def test_zeros_carry_nothing_fc6_is_kept_and_noise_without_an_embedding_is_refused():
    zeros = region_features(_frame(2), ["Mug", "Apple"], RegionsConfig(features="zeros"), "k")
    assert zeros.features.shape == (2, FEATURE_DIM) and not zeros.features.any()
    frame = _frame(2)
    assert region_features(frame, ["Mug", "Apple"], RegionsConfig(), "k") is frame
    with pytest.raises(RecipeError, match="feature_noise"):
        apply_overrides(BuildRecipe(), {"regions.features": "zeros", "regions.feature_noise": 1.0})
    with pytest.raises(RecipeError, match="regions.features"):
        apply_overrides(BuildRecipe(), {"regions.features": "clip"})


def test_builds_with_check_features_keep_every_other_array_and_validate(built_dataset, synth_root, tmp_path, capsys):
    """The same regions as the fc6 build but for the features; each true candidate carries its pair's type."""
    for features in ("type-embedding", "zeros"):
        out = tmp_path / features
        assert main(build_args(synth_root, out, "--set", f'regions.features="{features}"')) == 0
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["recipe"]["regions"]["features"] == features
        for name in ("boxes", "geometry", "scores", "classes", "iou"):
            assert np.array_equal(load_region_array(out, name), load_region_array(built_dataset, name)), name
        for split in ("train", "val", "test"):
            sample_file = f"samples/{split}.jsonl"
            assert (out / sample_file).read_bytes() == (built_dataset / sample_file).read_bytes()
        capsys.readouterr()
        assert main(["validate", str(out)]) == 0
        assert main(["stats", str(out)]) == 0
        assert f"region features        {features}" in capsys.readouterr().out
    features = load_region_array(tmp_path / "type-embedding", "features")
    iou, frame = load_region_array(built_dataset, "iou"), load_region_array(built_dataset, "frame")
    for pair in read_jsonl(built_dataset / "pairs.jsonl"):
        start, stop = pair["target_regions"]
        truth = start + int(np.argmax(iou[start:stop]))
        assert frame[truth] == 0 and np.array_equal(features[truth], type_vector(pair["object_type"]))
    assert not load_region_array(tmp_path / "zeros", "features").any()


def test_a_blind_region_embedder_sees_no_features_and_with_geometry_nothing():
    torch.manual_seed(0)
    regions = [Regions(torch.randn(2, 3, 1024), torch.rand(2, 3, 7), torch.ones(2, 3, dtype=torch.bool))]
    regions.append(Regions(torch.randn(2, 3, 1024), regions[0].geometry, regions[0].mask))
    regions.append(Regions(regions[1].features, torch.rand(2, 3, 7), regions[0].mask))
    outputs = {}
    for blind in ("none", "features", "geometry", "features+geometry"):
        torch.manual_seed(1)
        embedder = RegionEmbedder(ModelConfig(hidden=16, heads=4, blind=blind)).eval()
        outputs[blind] = [embedder(r) for r in regions]
    assert not torch.allclose(outputs["none"][0], outputs["none"][1])
    assert torch.equal(outputs["features"][0], outputs["features"][1])
    assert not torch.allclose(outputs["features"][1], outputs["features"][2])
    assert torch.equal(outputs["geometry"][1], outputs["geometry"][2])
    assert not torch.allclose(outputs["geometry"][0], outputs["geometry"][1])
    assert torch.equal(outputs["features+geometry"][0], outputs["features+geometry"][2])
    with pytest.raises(ValueError, match="blind"):
        ModelConfig(blind="eyes")


@pytest.mark.slow
def test_train_blind_records_the_control_and_compare_names_it(built_dataset, tmp_path, capsys):
    assert main([*quick_train_args(built_dataset, tmp_path / "seeing")]) == 0
    assert main([*quick_train_args(built_dataset, tmp_path / "blind"), "--blind"]) == 0
    assert "blind control: region features zeroed" in capsys.readouterr().out
    config = json.loads((tmp_path / "blind" / "seed-0" / "config.json").read_text())
    assert config["model"]["blind"] == "features" and config["recipe"]["model"]["blind"] == "features"
    assert json.loads((tmp_path / "blind" / "summary.json").read_text())["blind"] == "features"
    assert main(["compare", str(tmp_path / "seeing"), str(tmp_path / "blind")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("shefu ") and lines[2].startswith("shefu (blind: features) ")


@pytest.mark.slow
def test_a_small_model_on_type_features_beats_the_blind_control(tmp_path):
    """Learnability: on a planted build whose region features are a type embedding (each class's fixed vector plus
    noise 0.6) and whose boxes are drawn independently of the labels (no geometry cue), 300 steps of a small SHeFU
    reach well above the blind control, which sees the same build with the features zeroed and can only learn the
    label prior (50%). A regression in data loading, labels, model or loss drops the seeing run to the blind one.
    Measured (docs/results.md, learnability): seeing 79.2% at one thread, 72.9% at the suite's two (float rounding
    leads the runs apart after step 180), blind 50.0%, on 48 test samples (one is 2.1 points): the floor, 12
    points over the blind run (30 of 48), is 5 samples below the lower of the two (35)."""
    data = write_tiny_dataset(tmp_path / "data", seed=0)
    accuracy = {}
    for name, extra in (("seeing", ()), ("blind", ("--blind",))):
        run = tmp_path / name
        assert main(["train", str(data), "--run-dir", str(run), "--steps", "300", *TINY_TRAIN_FLAGS, *extra]) == 0
        accuracy[name] = json.loads((run / "seed-0" / "metrics.json").read_text())["test_accuracy"]
    assert accuracy["blind"] <= 0.6, accuracy  # the label prior: every test split is 50/50
    assert accuracy["seeing"] - max(accuracy["blind"], 0.5) >= 0.12, accuracy
