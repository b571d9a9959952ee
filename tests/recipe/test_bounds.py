"""The table of bounds (alfredfc/recipe/bounds.py): every numeric recipe key and every numeric flag of every command
takes its range from it; a value that would exhaust memory or time is refused before any work starts with one line
naming the key (or flag), the value, the range and why; a large value the table calls harmless goes through."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import typing

import pytest

from alfredfc.cli import COMMANDS, build_parser, main
from alfredfc.errors import RecipeError
from alfredfc.paths import RECIPES_DIR
from alfredfc.recipe import _RANGE, apply_overrides, key_range
from alfredfc.recipe.bounds import BOUNDS
from alfredfc.recipe.build import BuildRecipe
from alfredfc.recipe.detector import DetectorTrainRecipe
from alfredfc.training.recipe import TrainRecipe

SIDE = BOUNDS["detector_side"]
RECIPE_KINDS = (BuildRecipe, DetectorTrainRecipe, TrainRecipe)


def _numeric_fields(kind: type, prefix: str = ""):
    """(dotted key, field) of every int or float field of the recipe kind ``kind`` and its sections."""
    hints = typing.get_type_hints(kind)
    for field in dataclasses.fields(kind):
        if dataclasses.is_dataclass(hints[field.name]):
            yield from _numeric_fields(hints[field.name], f"{prefix}{field.name}.")
        elif hints[field.name] in (int, float):
            yield f"{prefix}{field.name}", field


@pytest.mark.parametrize("kind", RECIPE_KINDS, ids=lambda kind: kind.__name__)
def test_every_numeric_recipe_key_has_a_row_of_the_table(kind):
    keys = list(_numeric_fields(kind))
    assert len(keys) > 5
    missing = [key for key, field in keys if field.metadata.get(_RANGE) not in BOUNDS.values()]
    assert missing == []
    assert all(key_range(kind, key).why for key, _ in keys)


def _actions(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _actions(sub)
        else:
            yield parser.prog, action


def test_every_numeric_flag_has_a_row_of_the_table():
    """A flag is numeric by its type: a table row's (``bounded``), or int/TOML for a flag that overrides a recipe
    key, which that key's row checks; no other numeric type is left."""
    recipe_flags = {}
    for _, module_name, _ in COMMANDS:
        module = importlib.import_module(f"alfredfc.commands.{module_name}")
        for flags in (getattr(module, "RECIPE_FLAGS", ()), getattr(module, "TRAIN_FLAGS", ())):
            recipe_flags.update({flag.flag: flag.key for flag in flags})
    bounded, unbounded = 0, []
    for prog, action in _actions(build_parser()):
        allowed = getattr(action.type, "allowed", None)
        if allowed is not None:
            bounded += allowed in BOUNDS.values()
            continue
        flag = action.option_strings[-1] if action.option_strings else action.dest
        if action.type in (int, float) or getattr(action.type, "__name__", "") == "parse_value":
            kinds = [kind for kind in RECIPE_KINDS if flag in recipe_flags and key_range(kind, recipe_flags[flag])]
            if not kinds and flag not in ("--vocab", "--context"):
                unbounded.append(f"{prog} {flag}")
    assert unbounded == []
    assert bounded > 15


# (argv, what the one line must say): the acceptance's two commands, then more sizes of each family
TOO_LARGE = [
    (
        ["build", "--alfred-root", "R", "--out", "OUT", "--min-size", "100000", "--set", "detector.max_size=100000"],
        f"--min-size 100000: must be at least 1 and at most 2048 (recipe key detector.min_size) ({SIDE.why})",
    ),
    (
        ["train", "D", "--run-dir", "OUT", "--context-regions", "100000000"],
        "--context-regions 100000000: must be at least 1 and at most 1000 (recipe key model.context_regions) (K",
    ),
    (
        ["build", "--alfred-root", "R", "--out", "OUT", "--set", "detector.max_size=100000"],
        f"[detector]: max_size must be at least 1 and at most 2048, got 100000 ({SIDE.why})",
    ),
    (["build", "--alfred-root", "R", "--out", "OUT", "--batch-size", "5000"], "at most 256 (recipe key detector.batch"),
    (
        ["build", "--alfred-root", "R", "--out", "OUT", "--set", "detector.max_regions=1000000"],
        "max_regions must be at least 1 and at most 1000, got 1000000 (regions kept per frame",
    ),
    (
        ["build", "--alfred-root", "R", "--out", "OUT", "--set", "detector.calibration_frames=99999"],
        "calibration_frames must be at least 1 and at most 1024, got 99999",
    ),
    (
        ["train", "D", "--run-dir", "OUT", "--hidden", "1000000"],
        "--hidden 1000000: must be at least 1 and at most 4096",
    ),
    (["train", "D", "--run-dir", "OUT", "--max-tokens", "100000"], "at most 512 (recipe key model.max_tokens) (instr"),
    (["train", "D", "--run-dir", "OUT", "--layers", "1000"], "--layers 1000: must be at least 1 and at most 48"),
    (["train", "D", "--run-dir", "OUT", "--heads", "100000"], "--heads 100000: must be at least 1 and at most 128"),
    (["train", "D", "--run-dir", "OUT", "--batch-size", "1000000"], "at most 4096 (recipe key train.batch_size)"),
    (["train", "D", "--run-dir", "OUT", "--steps", "100000000000"], "at most 10000000 (recipe key train.steps)"),
    (["train", "D", "--run-dir", "OUT", "--vocab-size", "100000000"], "at most 262144 (recipe key tokenizer.vocab"),
    (
        ["train", "D", "--run-dir", "OUT", "--set", "model.ffn_ratio=1000"],
        "ffn_ratio must be at least 1 and at most 16",
    ),
    (
        ["detector", "train", "--alfred-root", "R", "--out", "OUT", "--set", "train.batch_size=100000"],
        "[train]: batch_size must be at least 1 and at most 256, got 100000",
    ),
    (
        ["detector", "train", "--alfred-root", "R", "--out", "OUT", "--set", "model.min_size=30000"],
        "[model]: min_size must be at least 1 and at most 2048, got 30000",
    ),
]


def _in_tmp(argv: list[str], tmp_path) -> list[str]:
    return [
        str(tmp_path / "out") if part == "OUT" else str(tmp_path / part) if part in ("R", "D") else part
        for part in argv
    ]


@pytest.mark.parametrize(
    ("argv", "message"), TOO_LARGE, ids=lambda value: " ".join(value[-2:]) if isinstance(value, list) else None
)
def test_a_size_that_would_exhaust_memory_is_refused_at_once(tmp_path, capsys, argv, message):
    """The ALFRED root and dataset named do not exist: the refusal comes before anything is read or written."""
    assert main(_in_tmp(argv, tmp_path)) == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error and message in error, error
    assert not (tmp_path / "out").exists()


TOO_LARGE_FLAGS = [
    (["demo", "--out", "OUT", "--episodes", "1000000000"], "at most 100000, got 1000000000 (episodes rendered"),
    (["synth", "--out", "OUT", "--episodes", "200000"], "argument --episodes: must be at least 1 and at most 100000"),
    (["train", "D", "--run-dir", "OUT", "--seeds", "1000000"], "argument --seeds: must be at least 1 and at most 1000"),
    (["export", "D", "--to", "OUT", "--context-regions", "100000000"], "at most 1000, got 100000000 (K regions"),
    (["export", "D", "--to", "OUT", "--row-group-rows", "1000000"], "at most 4096, got 1000000 (rows held in memory"),
    (["show", "D", "--grid", "100000"], "argument --grid: must be at least 1 and at most 1024, got 100000 (tiles"),
    (["evaluate", "D", "--max-drawn", "100000"], "argument --max-drawn: must be at least 0 and at most 1024"),
    (["report", "D", "--gallery", "100000"], "argument --gallery: must be at least 1 and at most 100, got 100000"),
]


@pytest.mark.parametrize(
    ("argv", "message"), TOO_LARGE_FLAGS, ids=lambda value: " ".join(value[-2:]) if isinstance(value, list) else None
)
def test_a_flag_that_would_exhaust_memory_is_a_usage_error(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        main(_in_tmp(argv, tmp_path))
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and message in error, error
    assert not (tmp_path / "out").exists()


def test_a_recipe_file_with_a_huge_size_is_refused_naming_the_file(tmp_path, capsys):
    recipe = tmp_path / "huge.toml"
    recipe.write_text(f'base = "{RECIPES_DIR / "demo.toml"}"\n[detector]\nmin_size = 100000\nmax_size = 100000\n')
    argv = ["build", "--alfred-root", str(tmp_path / "R"), "--out", str(tmp_path / "out"), "--recipe", str(recipe)]
    assert main(argv) == 1
    error = capsys.readouterr().err
    assert f"{recipe} [detector]: min_size must be at least 1 and at most 2048, got 100000" in error, error


@pytest.mark.parametrize(
    ("kind", "overrides"),
    [
        (BuildRecipe, {"detector.rpn_post_nms_top_n": 10**9, "regions.oracle_min_area": 10**9}),
        (BuildRecipe, {"samples.max_positives_per_instruction": 10**9, "samples.balance_ratio": 1e6}),
        (DetectorTrainRecipe, {"train.checkpoint_every": 10**12, "data.frame_stride": 10**9}),
        (DetectorTrainRecipe, {"train.rpn_post_nms_top_n_train": 10**9, "train.box_batch_size_per_image": 10**9}),
        (TrainRecipe, {"train.eval_every": 10**12}),
    ],
)
def test_a_large_value_the_table_calls_harmless_goes_through(kind, overrides):
    recipe = apply_overrides(kind(), overrides)
    for dotted, value in overrides.items():
        leaf = recipe
        for part in dotted.split("."):
            leaf = getattr(leaf, part)
        assert leaf == value
        assert key_range(kind, dotted).high is None and "large" in key_range(kind, dotted).why


def test_the_bound_is_inclusive_and_one_above_is_refused():
    assert (
        apply_overrides(BuildRecipe(), {"detector.min_size": 2048, "detector.max_size": 2048}).detector.min_size == 2048
    )
    with pytest.raises(RecipeError, match="max_size must be at least 1 and at most 2048, got 2049"):
        apply_overrides(BuildRecipe(), {"detector.max_size": 2049})
