"""Draw a sample (or a contact sheet of random samples) with its boxes and caption, as a PNG."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from alfredfc.dataset.format import SPLITS
from alfredfc.dataset.kinds import SAMPLE_KINDS
from alfredfc.recipe.flags import SEED, bounded


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, help="a finished alfredfc output folder")
    parser.add_argument("sample_id", nargs="?", help="the sample to draw (omit with --grid)")
    parser.add_argument(
        "--out",
        dest="png",
        type=Path,
        metavar="FILE.png",
        help="where to write the PNG (default: <sample_id>.png or grid.png here)",
    )
    parser.add_argument("--grid", type=bounded("grid"), metavar="N", help="a contact sheet of N random samples instead")
    parser.add_argument("--split", choices=SPLITS, help="--grid: only this split")
    parser.add_argument(
        "--kind", choices=tuple(SAMPLE_KINDS), help="--grid: only this negative kind (none = positives)"
    )
    parser.add_argument("--seed", type=SEED, default=0, help="--grid: which random samples (default 0)")


def run(args: argparse.Namespace) -> int:
    from alfredfc.dataset.format import load_contents
    from alfredfc.inspect import show

    if (args.sample_id is None) == (args.grid is None):
        print("alfredfc show: give either SAMPLE_ID or --grid N", file=sys.stderr)
        return 2
    contents = load_contents(args.out)
    if args.grid is not None:
        if args.grid < 1:
            print("alfredfc show: --grid needs N >= 1", file=sys.stderr)
            return 2
        samples = show.choose_samples(contents, args.grid, args.seed, args.split, args.kind)
        image = show.render_grid(contents, samples)
        png = args.png or Path("grid.png")
    else:
        image = show.render_sample(contents, show.find_sample(contents, args.sample_id))
        png = args.png or Path(f"{args.sample_id.replace('/', '_')}.png")
    show.write_png(png, image)
    print(f"wrote {png}")
    return 0
