"""Join the shard builds of one `alfredfc build --num-shards N --shard-index I` run into the finished dataset,
byte-identical to a one-process build. The shard folders are left as they are (delete them afterwards).

Before anything is merged, each shard is checked twice: its chunk files must be those its shard.json signs
(sha256), and what they say must pass the content checks of `alfredfc validate`, since a shard edited and re-signed
passes the first: its own chunks are assembled and sampled as the build would (in a scratch folder beside --out,
removed after) and checked for pairs and their region rows (IoUs against boxes, frames, scores, boxes in the frame,
finite features), masks against their method and threshold, samples (labels against IoUs and the recipe's
thresholds, negative kinds, pair and instruction joins, the format-3 rules) and balance and splits. A shard that
fails is refused, naming it, its chunk file, the episode and the first failing row."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("shards", type=Path, nargs="+", metavar="SHARD_DIR", help="the --out folders of the shards")
    parser.add_argument("--out", type=Path, required=True, help="output folder of the merged dataset")
    parser.add_argument("--force", action="store_true", help="replace the alfredfc output in a non-empty --out")
    parser.add_argument("--strict", action="store_true", help="exit 1 when any episode is rejected")


def run(args: argparse.Namespace) -> int:
    from alfredfc.commands.build import format_summary
    from alfredfc.inspect.shard_check import check_shard
    from alfredfc.stages.shard import merge_shards

    summary = merge_shards(args.out, args.shards, force=args.force, strict=args.strict, check=check_shard)
    print(format_summary(summary))
    return 0
