"""The whole pipeline on the embedded default: synthesise a small ALFRED root (with replay masks), build ALFRED-fc
from it with recipes/demo.toml, and print the summary and where the output is. With --trained-detector the regions
come from a detector the toolkit trains (recipes/detector-demo.toml) on a second synthetic root, cached in
OUT/detector/ after the first run."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from alfredfc.commands.build import add_build_options, run_build
from alfredfc.paths import RECIPES_DIR
from alfredfc.recipe.flags import SEED, bounded

DETECTOR_SEED_OFFSET = 1000  # the detector's root never shares a seed (or an episode) with the demo's root
# The build's inference settings for the demo detector: on the unseen demo root (48 pairs) they found the
# destination at IoU >= 0.7 in 81.2% of the pairs against 72.9% at torchvision's 0.05 and 1000 proposals (targets
# 14.6% both ways).
TRAINED_DETECTOR_BUILD = ("detector.score_threshold=0.01", "detector.rpn_post_nms_top_n=300")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("demo-out"), help="folder for the root and the dataset")
    parser.add_argument("--episodes", type=bounded("episodes"), default=48, help="synthetic episodes to generate")
    parser.add_argument("--synth-seed", type=SEED, default=0, help="seed of the synthetic root")
    parser.add_argument(
        "--trained-detector",
        action="store_true",
        help="regions from a detector trained here (first run: minutes) instead of the oracle",
    )
    parser.add_argument(
        "--detector-recipe",
        type=Path,
        default=RECIPES_DIR / "detector-demo.toml",
        help="recipe of that detector (default: %(default)s)",
    )
    add_build_options(parser)
    parser.set_defaults(recipe=RECIPES_DIR / "demo.toml")


def run(args: argparse.Namespace) -> int:
    from alfredfc.commands.build import RECIPE_FLAGS
    from alfredfc.recipe.build import BuildRecipe
    from alfredfc.recipe.flags import recipe_from_args
    from alfredfc.synth import generate_root

    # a bad flag or --set is refused before the root is written; the root has the recipe's task types in turn
    recipe = recipe_from_args(args, BuildRecipe, RECIPE_FLAGS)
    task_types = recipe.source.task_types
    root = args.out / "alfred"
    if not (root / "full_2.1.0").exists():
        generate_root(root, episodes=args.episodes, seed=args.synth_seed, replay_masks=True, task_types=task_types)
        kinds = "" if task_types == ("pick_and_place_simple",) else f" of {', '.join(task_types)}"
        print(f"synthetic ALFRED root: {root} ({args.episodes} episodes{kinds}, with replay masks)")
    dataset = args.out / ("alfred-fc-trained-detector" if args.trained_detector else "alfred-fc")
    settings = _trained_detector_settings(args) if args.trained_detector else []
    run_build(root, argparse.Namespace(**{**vars(args), "out": dataset, "set": [*settings, *args.set]}))
    print(f"dataset: {dataset}  (inspect it: alfredfc stats {dataset})")
    return 0


def _trained_detector_settings(args: argparse.Namespace) -> list[str]:
    """Train (or find cached) the demo detector and return the build's --set options that use it."""
    from alfredfc.detector.evaluate import trained_detector_config
    from alfredfc.detector.train import TrainRequest, train_detector
    from alfredfc.recipe import load_recipe, recipe_dict
    from alfredfc.recipe.detector import DetectorModelConfig, DetectorTrainRecipe
    from alfredfc.synth import generate_root

    root = args.out / "detector-alfred"
    if not (root / "full_2.1.0").exists():
        seed = args.synth_seed + DETECTOR_SEED_OFFSET
        generate_root(root, episodes=args.episodes, seed=seed, replay_masks=True)
        print(f"synthetic ALFRED root for the detector: {root} ({args.episodes} episodes, seed {seed})")
    recipe = load_recipe(args.detector_recipe, DetectorTrainRecipe)
    summary = train_detector(TrainRequest(root, args.out / "detector", recipe))
    print(
        f"demo detector: {summary.weights} ({summary.steps} steps, loss {summary.first_loss:.3f} -> "
        f"{summary.last_loss:.3f})"
    )
    stored = recipe_dict(trained_detector_config(summary.weights, summary.classes))  # its [model] too
    keys = ("weights", "classes", *(field.name for field in dataclasses.fields(DetectorModelConfig)))
    return [
        "regions.source=fasterrcnn_resnet50_fpn",
        "detector.random_init=false",
        *(f"detector.{key}={json.dumps(stored[key])}" for key in keys),
        *TRAINED_DETECTOR_BUILD,
    ]
