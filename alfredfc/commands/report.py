"""Write one self-contained HTML page about a build (or an export): the paper's table beside the build's, the
composition per split, rejects, masks, detection recall, regions, a gallery of samples and the provenance. The page
embeds its charts and pictures, runs no script and loads nothing: open it in any browser, offline."""

from __future__ import annotations

import argparse
from pathlib import Path

from alfredfc.recipe.flags import SEED, bounded


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, help="a finished alfredfc output folder, or an export folder")
    parser.add_argument(
        "--out", dest="html", type=Path, metavar="FILE.html", help="where to write the page (default: report.html here)"
    )
    parser.add_argument(
        "--gallery",
        type=bounded("gallery"),
        default=1,
        metavar="N",
        help="gallery samples of each kind per split (default: %(default)s)",
    )
    parser.add_argument("--seed", type=SEED, default=0, help="which gallery samples (default 0)")


def run(args: argparse.Namespace) -> int:
    from alfredfc.report import report, write_report

    path = write_report(args.html or Path("report.html"), report(args.out, args.gallery, args.seed))
    print(f"wrote {path}")
    return 0
