"""Train a Faster R-CNN on ALFRED's object and receptacle types from replay frames (``detector train``), and
measure it (``detector eval``: COCO mAP and the recall of the pairs' target and destination boxes at IoU >= 0.7)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from alfredfc.alfred.types import TRAIN_VALID_SPLITS
from alfredfc.paths import RECIPES_DIR
from alfredfc.recipe.detector import BACKBONES
from alfredfc.recipe.flags import THREADS, RecipeFlag, add_recipe_arguments, bounded

TRAIN_RECIPE = RECIPES_DIR / "detector.toml"
TRAIN_FLAGS = (
    RecipeFlag("--splits", "data.alfred_splits", {"nargs": "+", "help": "ALFRED splits to train on"}),
    RecipeFlag("--device", "train.device", {"help": "cpu or cuda"}),
    RecipeFlag("--iterations", "train.iterations", {"type": int, "help": "training steps"}),
    RecipeFlag("--backbone", "model.backbone", {"choices": BACKBONES}),
    RecipeFlag("--seed", "seed", {"type": int}),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="detector_command", required=True, metavar="SUBCOMMAND")
    train = sub.add_parser(
        "train",
        help="train a detector on an ALFRED root's replay frames",
        description="Train a Faster R-CNN on ALFRED's types; rerun the same command to resume.",
    )
    train.add_argument("--alfred-root", type=Path, required=True, help="ALFRED root with replay instance masks")
    train.add_argument("--out", type=Path, required=True, help="output folder (weights, classes, recipe, log)")
    train.add_argument("--weights", type=Path, help="start weights (a FasterRCNN state dict); default: from scratch")
    add_recipe_arguments(train, TRAIN_RECIPE, TRAIN_FLAGS)
    train.add_argument("--threads", type=THREADS, help="torch CPU threads (default: torch's choice)")
    train.add_argument("--force", action="store_true", help="start over in an --out that holds another run")
    train.set_defaults(run_detector=run_train, command_prog=train.prog)

    evaluate = sub.add_parser(
        "eval",
        help="COCO mAP and the pairs' box recall at IoU >= 0.7, per split",
        description="Evaluate detector weights on an ALFRED root.",
    )
    evaluate.add_argument("--alfred-root", type=Path, required=True)
    evaluate.add_argument("--weights", type=Path, required=True, help="detector.pth of `detector train`")
    evaluate.add_argument(
        "--classes",
        type=Path,
        help="class names: a preset (moca, et, alfworld-objects, ...) or a file (default: beside the weights)",
    )
    evaluate.add_argument("--splits", nargs="+", default=list(TRAIN_VALID_SPLITS))
    evaluate.add_argument("--backbone", choices=BACKBONES, help="default: from recipe.json beside the weights")
    evaluate.add_argument(
        "--frame-stride", type=bounded("stride"), default=5, help="COCO frames: every Nth replayed frame"
    )
    evaluate.add_argument("--positive-iou", type=bounded("iou_threshold", float), default=0.7)
    evaluate.add_argument(
        "--min-size",
        type=bounded("detector_side"),
        help="detector input size (default: recipe.json beside the weights, else 800)",
    )
    evaluate.add_argument(
        "--max-size",
        type=bounded("detector_side"),
        help="detector input size, longer side (default: recipe.json beside the weights, else 1333)",
    )
    evaluate.add_argument("--device", help="cpu or cuda")
    evaluate.add_argument("--threads", type=THREADS)
    evaluate.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    evaluate.set_defaults(run_detector=run_eval, command_prog=evaluate.prog)


def run(args: argparse.Namespace) -> int:
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    return args.run_detector(args)


def run_train(args: argparse.Namespace) -> int:
    from alfredfc.detector.train import TrainRequest, train_detector
    from alfredfc.recipe.detector import DetectorTrainRecipe
    from alfredfc.recipe.flags import recipe_from_args

    recipe = recipe_from_args(args, DetectorTrainRecipe, TRAIN_FLAGS)
    summary = train_detector(TrainRequest(args.alfred_root, args.out, recipe, args.weights, args.force))
    state = (
        "already trained"
        if summary.resumed_at == summary.steps
        else (f"resumed at step {summary.resumed_at}" if summary.resumed_at else "trained")
    )
    print(
        f"detector {state}: {summary.steps} steps on {summary.frames} frames in {summary.seconds:.0f} s; "
        f"loss {summary.first_loss:.3f} (first steps) -> {summary.last_loss:.3f} (last steps)"
    )
    print(f"weights: {summary.weights}\nclasses: {summary.classes}")
    return 0


def run_eval(args: argparse.Namespace) -> int:
    from alfredfc.detector.evaluate import EvalRequest, evaluate_detector, format_evaluation, trained_detector_config
    from alfredfc.detector.model import load_detector

    config = trained_detector_config(
        args.weights,
        args.classes,
        backbone=args.backbone,
        device=args.device,
        min_size=args.min_size,
        max_size=args.max_size,
    )
    request = EvalRequest(
        args.alfred_root, tuple(args.splits), frame_stride=args.frame_stride, positive_iou=args.positive_iou
    )
    evaluation = evaluate_detector(load_detector(config), request)
    print(format_evaluation(evaluation))
    if args.json:
        from alfredfc.dataset.io import write_text_atomic

        write_text_atomic(args.json, json.dumps(vars(evaluation), indent=2, sort_keys=True) + "\n")
    return 0
