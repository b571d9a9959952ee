"""The whole pipeline on the embedded default: synthesise a small ALFRED root (with replay masks), build ALFRED-fc
from it with recipes/demo.toml, and print the summary and where the output is."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from alfredfc.commands.build import add_recipe_arguments, run_build
from alfredfc.paths import RECIPES_DIR


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("demo-out"), help="folder for the root and the dataset")
    parser.add_argument("--episodes", type=int, default=48, help="synthetic episodes to generate")
    parser.add_argument("--synth-seed", type=int, default=0, help="seed of the synthetic root")
    add_recipe_arguments(parser)
    parser.set_defaults(recipe=RECIPES_DIR / "demo.toml")


def run(args: argparse.Namespace) -> int:
    from alfredfc.build.pipeline import BuildError
    from alfredfc.recipe import RecipeError
    from alfredfc.synth import generate_root

    root = args.out / "alfred"
    if not (root / "full_2.1.0").exists():
        generate_root(root, episodes=args.episodes, seed=args.synth_seed, replay_masks=True)
        print(f"synthetic ALFRED root: {root} ({args.episodes} episodes, with replay masks)")
    dataset_args = argparse.Namespace(**{**vars(args), "out": args.out / "alfred-fc"})
    try:
        run_build(root, dataset_args)
    except (BuildError, RecipeError) as error:
        print(f"alfredfc demo: error: {error}", file=sys.stderr)
        return 1
    print(f"dataset: {args.out / 'alfred-fc'}  (inspect it: alfredfc stats {args.out / 'alfred-fc'})")
    return 0
