"""Export a finished build as Parquet + a dataset card, the layout the Hugging Face Hub and `datasets` load without
a script (needs the `hub` extra: pip install "alfredfc[hub]")."""

from __future__ import annotations

import argparse
from pathlib import Path

from alfredfc.recipe.flags import bounded


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, help="a finished alfredfc output folder")
    parser.add_argument("--to", type=Path, required=True, metavar="DIR", help="the export folder (new or empty)")
    parser.add_argument(
        "--context-regions",
        type=bounded("context_regions"),
        default=None,
        metavar="K",
        help="context regions per frame in each row (default: model.context_regions of the "
        "training recipe, recipes/shefu.toml)",
    )
    parser.add_argument(
        "--shard-rows", type=bounded("shard_rows"), default=2000, help="rows per Parquet file (default: %(default)s)"
    )
    parser.add_argument(
        "--row-group-rows",
        type=bounded("row_group_rows"),
        default=64,
        help="rows per Parquet row group, the rows held in memory at once (default: %(default)s)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from alfredfc.export.layout import require_hub

    require_hub()
    from alfredfc.export.writer import ExportRequest, export_dataset

    context_regions = args.context_regions
    if context_regions is None:
        from alfredfc.paths import DEFAULT_TRAIN_RECIPE
        from alfredfc.recipe import load_recipe
        from alfredfc.training.recipe import TrainRecipe

        context_regions = load_recipe(DEFAULT_TRAIN_RECIPE, TrainRecipe).model.context_regions
    request = ExportRequest(
        args.out, args.to, context_regions, args.shard_rows, args.row_group_rows, progress=not args.no_progress
    )
    summary = export_dataset(request)
    rows = " / ".join(f"{split} {count}" for split, count in summary.rows.items())
    print(f"exported {args.out} to {summary.to}: rows {rows}, {summary.files} files, {summary.bytes / 2**20:.1f} MiB")
    return 0
