"""Dataset statistics: the paper's table (pairs, instructions, vocabulary, words) and per-split composition."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from alfredfc.commands.scan import add_coverage_arguments
from alfredfc.inspect.text import TOKENISATIONS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", nargs="?", type=Path, help="a finished alfredfc output folder")
    parser.add_argument(
        "--alfred-root",
        type=Path,
        help="instead of OUT: text statistics of the instructions an ALFRED root would contribute",
    )
    parser.add_argument(
        "--task-types",
        default="pick_and_place_simple",
        help="with --alfred-root: comma-separated ALFRED task types (recipes/alfred-fc-plus.toml: six)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.add_argument("--plot", type=Path, metavar="DIR", help="also write PNG charts into DIR (needs matplotlib)")
    parser.add_argument(
        "--tokenisation",
        choices=tuple(TOKENISATIONS),
        default="words",
        help="how words are counted (see alfredfc/inspect/text.py); default: words",
    )
    add_coverage_arguments(parser)  # with --alfred-root: the coverage of the recipe's detector classes


def run(args: argparse.Namespace) -> int:
    from alfredfc.inspect import stats

    if (args.out is None) == (args.alfred_root is None):
        print("alfredfc stats: give either OUT or --alfred-root", file=sys.stderr)
        return 2
    if args.alfred_root is not None:
        if args.plot:
            print("alfredfc stats: --plot needs OUT (an ALFRED root has only text statistics)", file=sys.stderr)
            return 2
        task_types = tuple(t for t in args.task_types.split(",") if t)
        from alfredfc.commands.scan import recipe_classes

        result = stats.alfred_root_stats(args.alfred_root, args.tokenisation, task_types, recipe_classes(args))
        text = stats.format_root_stats(result)
    else:
        from alfredfc.dataset.format import load_contents

        result = stats.dataset_stats(load_contents(args.out), args.tokenisation)
        text = stats.format_stats(result)
        if args.plot:
            from alfredfc.inspect.plot import plot_stats

            for path in plot_stats(result, args.plot):
                print(f"wrote {path}", file=sys.stderr)
    print(json.dumps(stats.stats_to_json(result), indent=2) if args.json else text)
    return 0
