"""The recipe tree: one parsing rule for every section and recipe kind, base recipes, overrides, the flags."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

from alfredfc.cli import main
from alfredfc.paths import RECIPES_DIR
from alfredfc.recipe import RecipeError, apply_overrides, load_recipe, parse_section, parse_set_options, recipe_dict
from alfredfc.recipe.build import BuildRecipe, MaskConfig
from alfredfc.recipe.detector import DetectorTrainRecipe
from alfredfc.training.recipe import TrainRecipe

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

KINDS = {
    "alfred-fc.toml": BuildRecipe,
    "demo.toml": BuildRecipe,
    "detector.toml": DetectorTrainRecipe,
    "detector-demo.toml": DetectorTrainRecipe,
    "shefu.toml": TrainRecipe,
}


@pytest.mark.parametrize("name", ["alfred-fc.toml", "detector.toml", "shefu.toml"])
def test_the_defaults_are_the_shipped_recipe_key_for_key_in_its_order(name):
    """What manifests and run folders record is the tree serialised: for a recipe without a base it must be the
    TOML file as read, the same keys in the same order with the same values and types (json bytes)."""
    with open(RECIPES_DIR / name, "rb") as f:
        shipped = tomllib.load(f)
    kind = KINDS[name]
    assert json.dumps(recipe_dict(kind())) == json.dumps(shipped)
    assert json.dumps(recipe_dict(load_recipe(RECIPES_DIR / name, kind))) == json.dumps(shipped)


def test_a_base_recipe_is_taken_and_the_named_keys_replaced():
    demo = load_recipe(RECIPES_DIR / "demo.toml", BuildRecipe)
    full = load_recipe(RECIPES_DIR / "alfred-fc.toml", BuildRecipe)
    assert demo.name == "ALFRED-fc-demo" and demo.regions.source == "oracle" and demo.detector.min_size == 300
    assert demo.split.sizes == {"train": 400, "val": 60, "test": 100}
    assert demo.samples == full.samples and demo.detector.score_threshold == full.detector.score_threshold
    assert list(recipe_dict(demo)) == list(recipe_dict(full))  # the base's key order
    detector = load_recipe(RECIPES_DIR / "detector-demo.toml", DetectorTrainRecipe)
    assert detector.model.backbone == "resnet18" and detector.train.momentum == 0.9
    assert detector.data.alfred_splits == ("train", "valid_seen", "valid_unseen")


def test_a_missing_key_takes_its_default_and_an_unknown_one_names_the_file_and_the_known_keys(tmp_path):
    recipe = tmp_path / "small.toml"
    recipe.write_text('name = "small"\n[detector]\nmin_size = 300\n', encoding="utf-8")
    loaded = load_recipe(recipe, BuildRecipe)
    assert loaded.name == "small" and loaded.detector.min_size == 300 and loaded.detector.max_size == 1333
    assert loaded.mask == MaskConfig() and loaded.version == "2.0"
    recipe.write_text("[detector]\nmin_sise = 300\n", encoding="utf-8")
    unknown = rf"{re.escape(str(recipe))} \[detector\]: unknown key\(s\) \['min_sise'\]; known: .*'min_size'"
    with pytest.raises(RecipeError, match=unknown):
        load_recipe(recipe, BuildRecipe)


def test_an_unknown_key_of_a_recipe_with_a_base_is_reported_in_its_own_file(tmp_path):
    child = tmp_path / "child.toml"
    child.write_text(f'base = "{RECIPES_DIR / "alfred-fc.toml"}"\n[samples]\nnegative_ratio = 2\n', encoding="utf-8")
    unknown = rf"{re.escape(str(child))} \[samples\]: unknown key\(s\) \['negative_ratio'\]"
    with pytest.raises(RecipeError, match=unknown):
        load_recipe(child, BuildRecipe)
    child.write_text('base = "missing.toml"\n', encoding="utf-8")
    with pytest.raises(RecipeError, match="missing.toml: recipe file not found"):
        load_recipe(child, BuildRecipe)


def test_a_wrong_type_is_an_error_and_a_value_is_kept_as_given():
    with pytest.raises(RecipeError, match=r"\[detector\]: min_size must be an integer, got '300'"):
        parse_section(BuildRecipe, {"detector": {"min_size": "300"}}, "r.toml")
    with pytest.raises(RecipeError, match=r"r.toml: seed must be an integer, got True"):
        parse_section(BuildRecipe, {"seed": True}, "r.toml")
    with pytest.raises(RecipeError, match=r"\[source\]: alfred_splits must be a list, got 'train'"):
        parse_section(BuildRecipe, {"source": {"alfred_splits": "train"}}, "r.toml")
    with pytest.raises(RecipeError, match=r"\[split\]: sizes.val must be an integer, got 1.5"):
        parse_section(BuildRecipe, {"split": {"sizes": {"train": 1, "val": 1.5, "test": 1}}}, "r.toml")
    kept = parse_section(BuildRecipe, {"mask": {"min_confidence": 1}}, "r.toml")
    assert recipe_dict(kept)["mask"]["min_confidence"] == 1 and json.dumps(recipe_dict(kept)["mask"]).count("1.0") == 0


def test_each_section_checks_its_own_values():
    with pytest.raises(RecipeError, match=r"\[mask\]: mask.uncertain must be one of \('reject', 'keep'\), got 'drop'"):
        parse_section(BuildRecipe, {"mask": {"uncertain": "drop"}}, "r.toml")
    with pytest.raises(RecipeError, match=r"\[mask\]: min_confidence must be at least 0 and at most 1, got 1.5"):
        parse_section(BuildRecipe, {"mask": {"min_confidence": 1.5}}, "r.toml")
    with pytest.raises(RecipeError, match=r"\[regions\]: regions.source must be one of"):
        parse_section(BuildRecipe, {"regions": {"source": "yolo"}}, "r.toml")
    with pytest.raises(RecipeError, match=r"\[model\]: detector backbone must be one of"):
        parse_section(DetectorTrainRecipe, {"model": {"backbone": "resnet101"}}, "d.toml")
    with pytest.raises(RecipeError, match=r"train.optimizer must be one of \('sgd', 'adamw'\), got 'adam'"):
        parse_section(DetectorTrainRecipe, {"train": {"optimizer": "adam"}}, "d.toml")


def test_overrides_replace_known_keys_only_and_are_checked_by_the_same_rule():
    recipe = load_recipe(RECIPES_DIR / "alfred-fc.toml", BuildRecipe)
    changed = apply_overrides(
        recipe, parse_set_options(["split.sizes.val=100", 'detector.device="cuda"', "samples.region_negative=either"])
    )
    assert changed.split.sizes["val"] == 100 and changed.detector.device == "cuda"
    assert changed.samples.region_negative == "either" and recipe.split.sizes["val"] == 642
    with pytest.raises(RecipeError, match=r"unknown recipe key 'detector.min_sise' \(known here: .*min_size"):
        apply_overrides(recipe, {"detector.min_sise": 1})
    with pytest.raises(RecipeError, match="unknown recipe section 'detectr'"):
        apply_overrides(recipe, {"detectr.min_size": 1})
    with pytest.raises(RecipeError, match="'split.sizes' is a section"):
        apply_overrides(recipe, {"split.sizes": 1})
    with pytest.raises(RecipeError, match="min_size must be an integer, got 'big'"):
        apply_overrides(recipe, parse_set_options(["detector.min_size=big"]))
    with pytest.raises(RecipeError, match="expected section.key=value"):
        parse_set_options(["detector.min_size"])


def test_paths_round_trip_with_empty_meaning_none():
    recipe = apply_overrides(BuildRecipe(), {"detector.weights": "/w/detector.pth"})
    assert recipe.detector.weights == Path("/w/detector.pth") and recipe.detector.classes is None
    assert recipe_dict(recipe)["detector"]["weights"] == "/w/detector.pth"
    assert recipe_dict(recipe)["detector"]["classes"] == ""


def test_the_cli_refuses_a_bad_recipe_key_with_a_clear_error(tmp_path, capsys):
    assert (
        main(["build", "--alfred-root", str(tmp_path), "--out", str(tmp_path / "out"), "--set", "mask.fil=mean"]) == 1
    )
    error = capsys.readouterr().err
    assert "alfredfc build: error: unknown recipe key 'mask.fil'" in error and "fill" in error
    assert not (tmp_path / "out").exists()
    assert (
        main(
            [
                "detector",
                "train",
                "--alfred-root",
                str(tmp_path),
                "--out",
                str(tmp_path / "det"),
                "--set",
                "train.optimizer=adam",
            ]
        )
        == 1
    )
    assert "train.optimizer must be one of" in capsys.readouterr().err
