"""Bad flag values: every numeric flag of every command is range-checked before anything is written, and the
refusal is one line naming the flag, never a traceback (argparse's usage errors exit 2, a recipe key's flag 1);
--out that is the ALFRED root, holds it, lies in its split folders or under a file is refused saying why."""

from __future__ import annotations

from pathlib import Path

import pytest

from alfredfc.cli import main
from alfredfc.paths import RECIPES_DIR

SEED_RANGE = "must be at least 0 and at most 4294967295"
THREAD_RANGE = "must be at least 1 and at most 1024"


def _usage_error(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error, error
    return error


# (argv with OUT for the output folder, the flag's message); each kind of flag at both ends of its range
PLAIN_FLAGS = [
    (["build", "--alfred-root", "R", "--out", "OUT", "--threads", "-1"], f"argument --threads: {THREAD_RANGE}, got -1"),
    (["build", "--alfred-root", "R", "--out", "OUT", "--threads", str(2**64)], f"argument --threads: {THREAD_RANGE}"),
    (["build", "--alfred-root", "R", "--out", "OUT", "--workers", "0"], f"argument --workers: {THREAD_RANGE}"),
    (["build", "--alfred-root", "R", "--out", "OUT", "--num-shards", "0"], "argument --num-shards: must be at least 1"),
    (
        ["build", "--alfred-root", "R", "--out", "OUT", "--shard-index", "-1"],
        "argument --shard-index: must be at least 0",
    ),
    (["build", "--alfred-root", "R", "--out", "OUT", "--limit", "1.5"], "argument --limit: '1.5' is not an integer"),
    (["demo", "--out", "OUT", "--episodes", "0"], "argument --episodes: must be at least 1 and at most 100000, got 0"),
    (["demo", "--out", "OUT", "--synth-seed", "-1"], f"argument --synth-seed: {SEED_RANGE}, got -1"),
    (["synth", "--out", "OUT", "--episodes", "-3"], "argument --episodes: must be at least 1 and at most 100000"),
    (["synth", "--out", "OUT", "--episodes", "2", "--seed", str(2**32)], f"argument --seed: {SEED_RANGE}"),
    (
        ["detector", "train", "--alfred-root", "R", "--out", "OUT", "--threads", "0"],
        f"argument --threads: {THREAD_RANGE}",
    ),
    (
        ["detector", "eval", "--alfred-root", "R", "--weights", "W", "--frame-stride", "0"],
        "argument --frame-stride: must be at least 1",
    ),
    (
        ["detector", "eval", "--alfred-root", "R", "--weights", "W", "--positive-iou", "nan"],
        "argument --positive-iou: must be a finite number",
    ),
    (
        ["detector", "eval", "--alfred-root", "R", "--weights", "W", "--positive-iou", "1.5"],
        "argument --positive-iou: must be above 0 and at most 1",
    ),
    (["show", "D", "--grid", "0"], "argument --grid: must be at least 1"),
    (["show", "D", "--grid", "2", "--seed", "-1"], f"argument --seed: {SEED_RANGE}"),
    (["split", "D", "--seed", "-1"], f"argument --seed: {SEED_RANGE}, got -1"),
    (["export", "D", "--to", "OUT", "--shard-rows", "0"], "argument --shard-rows: must be at least 1"),
    (["export", "D", "--to", "OUT", "--context-regions", "-1"], "argument --context-regions: must be at least 1"),
    (["train", "D", "--run-dir", "OUT", "--seeds", "0"], "argument --seeds: must be at least 1"),
    (["train", "D", "--run-dir", "OUT", "--seed", "-1"], f"argument --seed: {SEED_RANGE}"),
    (["rank", "RUN", "--data", "D", "--pair-index", "-1"], "argument --pair-index: must be at least 0"),
    (["evaluate", "RUN", "--max-drawn", "-1"], "argument --max-drawn: must be at least 0"),
    (["evaluate", "RUN", "--tiny-area", "-1"], "argument --tiny-area: must be at least 0 and at most 90000"),
    (["report", "D", "--gallery", "0"], "argument --gallery: must be at least 1 and at most 100, got 0"),
    (["report", "D", "--seed", str(2**32)], f"argument --seed: {SEED_RANGE}"),
]


@pytest.mark.parametrize(
    ("argv", "message"),
    PLAIN_FLAGS,
    ids=lambda value: " ".join(value[:1] + value[-2:]) if isinstance(value, list) else None,
)
def test_a_bad_flag_value_is_one_line_before_anything_is_written(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    argv = [
        str(out) if part == "OUT" else str(tmp_path / part) if part in ("R", "D", "W", "RUN") else part for part in argv
    ]
    error = _usage_error(argv, capsys)
    assert message in error and error.startswith("alfredfc "), error
    assert not out.exists()


# a flag that overrides a recipe key is checked by that key's Range, and the error names the flag
RECIPE_FLAGS = [
    (["build", "--alfred-root", "R", "--out", "OUT", "--seed", "-1"], f"--seed -1: {SEED_RANGE} (recipe key seed)"),
    (["demo", "--out", "OUT", "--seed", str(2**64)], f"--seed {2**64}: {SEED_RANGE}"),
    (
        ["detector", "train", "--alfred-root", "R", "--out", "OUT", "--iterations", "0"],
        "--iterations 0: must be at least 1 and at most 10000000 (recipe key train.iterations)",
    ),
    (["detector", "train", "--alfred-root", "R", "--out", "OUT", "--seed", "-1"], f"--seed -1: {SEED_RANGE}"),
    (["train", "D", "--run-dir", "OUT", "--steps", "-1"], "--steps -1: must be at least 1 and at most 10000000 ("),
    (["train", "D", "--run-dir", "OUT", "--lr=-1e-4"], "--lr -0.0001: must be above 0 (recipe key train.lr)"),
    (["train", "D", "--run-dir", "OUT", "--dropout", "2"], "--dropout 2: must be at least 0 and at most 1"),
    (["train", "D", "--run-dir", "OUT", "--eval-every", "0"], "--eval-every 0: must be at least 1"),
    (["train", "D", "--run-dir", "OUT", "--context-regions", "-1"], "--context-regions -1: must be at least 1"),
    (
        ["train", "D", "--run-dir", "OUT", "--seed", str(2**32 - 2), "--seeds", "3"],
        "the last seed must be at most 4294967295",
    ),
    (
        ["build", "--alfred-root", "R", "--out", "OUT", "--set", "seed=-5"],
        f"overridden recipe: seed {SEED_RANGE}, got -5",
    ),
    (
        ["train", "D", "--run-dir", "OUT", "--set", "train.beta1=1.0"],
        "overridden recipe [train]: beta1 must be at least 0 and below 1, got 1.0",
    ),
]


@pytest.mark.parametrize(
    ("argv", "message"),
    RECIPE_FLAGS,
    ids=lambda value: " ".join(value[:1] + value[-2:]) if isinstance(value, list) else None,
)
def test_a_recipe_flag_out_of_range_names_the_flag(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    argv = [str(out) if part == "OUT" else str(tmp_path / part) if part in ("R", "D") else part for part in argv]
    if argv[0] in ("build", "demo"):
        argv += ["--recipe", str(RECIPES_DIR / "demo.toml")]
    assert main(argv) == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error and message in error, error
    assert not out.exists()


def test_a_recipe_file_out_of_range_names_the_file_and_key(tmp_path, capsys):
    recipe = tmp_path / "mine.toml"
    recipe.write_text(f'base = "{RECIPES_DIR / "demo.toml"}"\n[detector]\nseed = -1\n')
    assert main(["build", "--alfred-root", str(tmp_path), "--out", str(tmp_path / "out"), "--recipe", str(recipe)]) == 1
    assert f"{recipe} [detector]: seed {SEED_RANGE}, got -1" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def _root(tmp_path: Path) -> Path:
    root = tmp_path / "alfred"
    (root / "full_2.1.0" / "train").mkdir(parents=True)
    return root


@pytest.mark.parametrize(
    ("where", "message"),
    [
        (lambda root: root, "is the ALFRED root; the dataset needs a folder of its own outside it, e.g. "),
        (lambda root: root.parent, "holds the ALFRED root"),
        (
            lambda root: root / "full_2.1.0" / "train" / "alfred-fc",
            "inside the ALFRED root's full_2.1.0/, which the build reads",
        ),
    ],
)
def test_out_in_the_alfred_root_is_refused_saying_why(tmp_path, capsys, where, message):
    root = _root(tmp_path)
    before = sorted(tmp_path.rglob("*"))
    out = where(root)
    assert (
        main(["build", "--alfred-root", str(root), "--out", str(out), "--recipe", str(RECIPES_DIR / "demo.toml")]) == 1
    )
    error = capsys.readouterr().err
    assert error == f"alfredfc build: error: --out {out}: {message}" + error.split(message, 1)[1], error
    assert error.count("\n") == 1 and "disk space" not in error
    assert sorted(tmp_path.rglob("*")) == before


def test_out_under_a_file_is_refused_saying_so(tmp_path, capsys):
    (tmp_path / "taken").write_text("mine")
    out = tmp_path / "taken" / "sub" / "alfred-fc"
    assert (
        main(
            [
                "build",
                "--alfred-root",
                str(_root(tmp_path)),
                "--recipe",
                str(RECIPES_DIR / "demo.toml"),
                "--out",
                str(out),
            ]
        )
        == 1
    )
    error = capsys.readouterr().err
    assert error == (
        f"alfredfc build: error: --out {out}: {tmp_path / 'taken'} is a file, not a folder, so nothing "
        "can be made under it; choose another --out\n"
    )
    assert (tmp_path / "taken").read_text() == "mine"


def test_detector_train_and_export_under_a_file_are_refused_saying_so(tmp_path, capsys):
    (tmp_path / "taken").write_text("mine")
    under = tmp_path / "taken" / "sub"
    assert main(["detector", "train", "--alfred-root", str(_root(tmp_path)), "--out", str(under)]) == 1
    assert capsys.readouterr().err == (
        f"alfredfc detector train: error: --out {under}: {tmp_path / 'taken'} is a "
        "file, not a folder; choose another --out\n"
    )
    assert main(["export", str(tmp_path), "--to", str(under)]) == 1
    assert capsys.readouterr().err == (
        f"alfredfc export: error: --to {under}: {tmp_path / 'taken'} is a file, not a "
        "folder, so nothing can be made under it; choose another --to\n"
    )
    assert (tmp_path / "taken").read_text() == "mine"
