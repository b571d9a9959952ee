"""Check a finished output: checksums, schema, labels, balance, split disjointness, features. Exit 1 on problems.

It also says (without failing) where the installed package versions differ from those the dataset was built with:
a rebuild is byte-identical only with the same ones."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, help="a finished alfredfc output folder")


def run(args: argparse.Namespace) -> int:
    from alfredfc.inspect.validate import environment_notes, summary, validate_dataset

    problems = validate_dataset(args.out)
    for note in environment_notes(args.out):
        print(f"note: {note}")
    if problems:
        print(f"{args.out}: {len(problems)} problem(s):", file=sys.stderr)
        for problem in problems:
            print(f"  {problem}", file=sys.stderr)
        return 1
    print(summary(args.out))
    return 0
