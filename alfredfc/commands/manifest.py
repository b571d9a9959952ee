"""Write the source manifest of an ALFRED root: one line per trajectory with its pair status and sha256.

The shipped manifest was made with:
    alfredfc manifest --alfred-root ../shared/alfred/json_2.1.0 \
        --out manifests/alfred-json_2.1.0-pick_and_place_simple.jsonl
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--alfred-root", type=Path, required=True, help="json_2.1.0/ or full_2.1.0/, or their parent")
    parser.add_argument("--out", type=Path, required=True, help="the .jsonl file to write")
    parser.add_argument("--task-types", default="pick_and_place_simple", help="comma-separated ALFRED task types")


def run(args: argparse.Namespace) -> int:
    from alfredfc.alfred.manifest import write_manifest
    from alfredfc.alfred.walk import walk_episodes

    task_types = tuple(t for t in args.task_types.split(",") if t)
    try:
        count = write_manifest(args.out, walk_episodes(args.alfred_root, task_types=task_types, check_frames=False))
    except FileNotFoundError as error:
        print(f"alfredfc manifest: {error}", file=sys.stderr)
        return 2
    print(f"wrote {count} trajectories to {args.out}")
    return 0
