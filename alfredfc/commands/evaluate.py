"""Accuracy (y = y_targ AND y_dest) of a trained run's best checkpoint(s) on one split of a dataset."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, help="a training run directory or one of its seed-* directories")
    parser.add_argument("--data", type=Path, help="dataset OUT/ (default: the one the run was trained on)")
    parser.add_argument("--split", choices=("train", "val", "test"), default="test")
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu")


def run(args: argparse.Namespace) -> int:
    import torch

    from alfredfc.data import open_split
    from alfredfc.train import evaluate, load_trained, mean_std, seed_dirs

    device = torch.device(args.device)
    accuracies = []
    for seed_dir in seed_dirs(args.run_dir):
        model, tokenizer, stored = load_trained(seed_dir, device)
        data = args.data or Path(stored["data"])
        result = evaluate(model, open_split(data, args.split, model.config.context_regions), tokenizer, device)
        accuracies.append(result["accuracy"])
        print(f"{seed_dir}: {args.split} accuracy {100 * result['accuracy']:.1f} % on {result['samples']} samples")
    mean, std = mean_std(accuracies)
    print(f"{args.split} accuracy {100 * mean:.1f} +- {100 * std:.1f} % over {len(accuracies)} seed(s)")
    return 0
