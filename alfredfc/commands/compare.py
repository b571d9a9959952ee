"""Print the table of trained models (test accuracy at the best validation step, mean +- std over seeds), the p-value
of Welch's t-test of each against the first, and their test TP / TN / FP / FN counts per mode and per sample."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dirs", type=Path, nargs="+", help="training run directories (each with summary.json)")


def run(args: argparse.Namespace) -> int:
    from alfredfc.training.results import comparison_table

    summaries = []
    for run_dir in args.run_dirs:
        path = run_dir / "summary.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: not found; train that run first")
        summaries.append(json.loads(path.read_text()))
    print(comparison_table(summaries))
    return 0
