"""Accuracy (y = y_targ AND y_dest) and TP / TN / FP / FN counts of a trained run's best checkpoint(s) on one split
of a dataset, and the ranking evaluation (recall@1, recall@5, MRR of a true pair among all M x N candidate pairs of
each instruction's image pair; alfredfc.rank.rank_split); with --errors, the paper's error analysis (a Fig. 3-like
grid of the errors and a CSV to categorise)."""

from __future__ import annotations

import argparse
from pathlib import Path

from alfredfc.dataset.format import SPLITS
from alfredfc.recipe import DEVICES
from alfredfc.recipe.flags import bounded


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, help="a training run directory or one of its seed-* directories")
    parser.add_argument("--data", type=Path, help="dataset OUT/ (default: the one the run was trained on)")
    parser.add_argument("--split", choices=SPLITS, default="test")
    parser.add_argument("--device", choices=DEVICES, default="cpu")
    parser.add_argument(
        "--errors",
        type=Path,
        metavar="DIR",
        help="write DIR/<seed-dir>/errors.png (wrong samples, drawn like Fig. 3) and errors.csv "
        "(one row per wrong sample and mode, category pre-filled where a rule can tell)",
    )
    parser.add_argument(
        "--tiny-area",
        type=bounded("frame_area", float),
        default=None,
        help="--errors: the TR rule's box area in pixels (default 32 x 32)",
    )
    parser.add_argument("--max-drawn", type=bounded("drawn"), default=24, help="--errors: samples drawn in the grid")


def run(args: argparse.Namespace) -> int:
    import torch

    from alfredfc.training.results import format_ranking, mean_std
    from alfredfc.training.runs import seed_dirs

    device = torch.device(args.device)
    accuracies, rankings = [], []
    for seed_dir in seed_dirs(args.run_dir):
        result = evaluate_seed(args, seed_dir, device)
        accuracies.append(result.summary["accuracy"])
        rankings.append(result.ranking)
    mean, std = mean_std(accuracies)
    print(
        f"{args.split} accuracy {100 * mean:.1f} +- {100 * std:.1f} % over {len(accuracies)} seed(s); "
        f"{format_ranking(rankings)}"
    )
    return 0


def evaluate_seed(args: argparse.Namespace, seed_dir: Path, device):
    """One seed's best checkpoint on the split: accuracy, TP / TN / FP / FN, ranking, and the error analysis."""
    from alfredfc.errors import DatasetError
    from alfredfc.export.layout import is_export
    from alfredfc.metrics import COUNTS
    from alfredfc.training.predict import evaluate_split
    from alfredfc.training.results import format_ranking
    from alfredfc.training.runs import load_trained

    model, tokenizer, stored = load_trained(seed_dir, device)
    data = args.data or Path(stored["data"])
    if args.errors and is_export(data):
        raise DatasetError(f"{data}: an export has no frames to draw; give --data the build folder for --errors")
    result = evaluate_split(model, tokenizer, data, args.split, device)
    summary = result.summary
    counts = "  ".join(
        f"{column}: " + "/".join(str(c[k]) for k in COUNTS) for column, c in summary["confusion"].items()
    )
    print(
        f"{seed_dir}: {args.split} accuracy {100 * summary['accuracy']:.1f} % on {summary['samples']} samples; "
        f"TP/TN/FP/FN {counts}"
    )
    if "both modes" in summary["confusion"]:
        both = summary["confusion"]["both modes"]
        print(
            f"  both modes: TP + FN = {both['tp'] + both['fn']}, TN + FP = {both['tn'] + both['fp']} "
            f"(the paper's identity on a default build: each = the {summary['samples']} samples)"
        )
    print(f"  {format_ranking([result.ranking])}")
    if args.errors:
        write_errors(args, data, seed_dir, result.predictions)
    return result


def write_errors(args: argparse.Namespace, data: Path, seed_dir: Path, predictions) -> None:
    from alfredfc.dataset.format import load_contents
    from alfredfc.inspect.errors import TINY_AREA, write_error_analysis

    report = write_error_analysis(
        load_contents(data),
        args.split,
        predictions,
        args.errors / seed_dir.name,
        TINY_AREA if args.tiny_area is None else args.tiny_area,
        args.max_drawn,
    )
    print(
        f"  {report.errors} errors in {report.samples} samples ({report.categorised} categorised by rule): "
        f"{report.table}" + (f", {report.drawn} drawn in {report.grid}" if report.drawn else "")
    )
