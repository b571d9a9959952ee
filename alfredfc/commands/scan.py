"""Count what an ALFRED root holds for ALFRED-fc: per split, episodes of the selected task types, their placements
(image pairs, alfred.pairs: two in a pick-two episode), the pairs' instructions, pairs whose two frames are present,
and why the others cannot be used. Frames are not needed (a json-only root is fine); with --check-frames, missing or
undecodable frames become reject reasons. The root is compared with the shipped source manifest, which says whether
it can reproduce the dataset. Last, the share of its pairs whose target and destination types the recipe's detector
classes can name, and the types they cannot (``alfredfc.inspect.coverage``; ``--detector-classes`` another list).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

from alfredfc.alfred.types import TASK_TYPES


def add_coverage_arguments(parser: argparse.ArgumentParser) -> None:
    """The recipe whose detector classes the coverage is of (default: the paper's, torchvision's COCO classes)."""
    from alfredfc.paths import DEFAULT_RECIPE
    from alfredfc.recipe.classes import DETECTOR_FILE_FLAGS
    from alfredfc.recipe.flags import add_recipe_arguments

    add_recipe_arguments(parser, DEFAULT_RECIPE, DETECTOR_FILE_FLAGS)


def recipe_classes(args: argparse.Namespace) -> tuple[tuple[str, ...], str]:
    """The class names of the recipe's detector (``add_coverage_arguments``) and what they are."""
    from alfredfc.recipe.build import BuildRecipe
    from alfredfc.recipe.classes import DETECTOR_FILE_FLAGS, recipe_class_names
    from alfredfc.recipe.flags import recipe_from_args

    return recipe_class_names(recipe_from_args(args, BuildRecipe, DETECTOR_FILE_FLAGS).detector)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from alfredfc.alfred.manifest import MANIFEST_NAME
    from alfredfc.paths import MANIFESTS_DIR

    parser.add_argument("--alfred-root", type=Path, required=True, help="json_2.1.0/ or full_2.1.0/, or their parent")
    parser.add_argument("--task-types", default=",".join(TASK_TYPES), help="comma-separated ALFRED task types")
    parser.add_argument("--json", action="store_true", help="print the counts as one JSON object")
    parser.add_argument(
        "--jsonl", type=Path, help="write one JSON line per placement (per episode without one) to this file"
    )
    parser.add_argument("--check-frames", action="store_true", help="reject episodes whose frames are missing/bad")
    parser.add_argument(
        "--follow-symlinks",
        action="store_true",
        help="read episodes through symlinks that leave the root (default: reject them)",
    )
    parser.add_argument(
        "--manifest",
        type=Path,
        default=MANIFESTS_DIR / MANIFEST_NAME,
        help="source manifest to compare with (default: the shipped json_2.1.0 one)",
    )
    add_coverage_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from alfredfc.alfred.manifest import compare_with_manifest, read_manifest
    from alfredfc.alfred.summary import scan_record, summarise
    from alfredfc.alfred.types import ALL_SPLITS, TRAIN_VALID_SPLITS
    from alfredfc.alfred.walk import find_split_dirs, walk_episodes
    from alfredfc.inspect.coverage import coverage, format_coverage, scan_pair_types

    classes = recipe_classes(args)
    task_types = tuple(t for t in args.task_types.split(",") if t)
    try:
        split_dirs = find_split_dirs(args.alfred_root)
        entries = read_manifest(args.manifest)
    except (FileNotFoundError, ValueError) as error:
        print(f"alfredfc scan: {error}", file=sys.stderr)
        return 2
    splits = tuple(split for split in ALL_SPLITS if split in split_dirs)
    scans = list(
        walk_episodes(
            args.alfred_root,
            splits,
            task_types,
            check_frames=args.check_frames,
            follow_external_symlinks=args.follow_symlinks,
        )
    )
    if args.jsonl is not None:
        from alfredfc.dataset.io import write_text_atomic

        write_text_atomic(args.jsonl, "".join(json.dumps(scan_record(scan)) + "\n" for scan in scans))
    report = summarise(scans)
    comparison = compare_with_manifest(scans, entries, args.manifest, TRAIN_VALID_SPLITS, task_types)
    report["manifest"] = {
        "path": str(comparison.manifest_path),
        "matching": comparison.matching,
        "missing": list(comparison.missing),
        "modified": list(comparison.modified),
        "unlisted": list(comparison.unlisted),
    }
    report["root"] = {split: str(path) for split, path in split_dirs.items()}
    found = coverage(scan_pair_types(scans), *classes)
    report["coverage"] = asdict(found)
    print(json.dumps(report) if args.json else _text(report) + "\n" + format_coverage(found))
    return 0


def _text(report: dict) -> str:
    lines = [f"{'split':<14}{'episodes':>10}{'pairs':>8}{'instructions':>14}{'frames_present':>16}"]
    for split, counts in report["splits"].items():
        lines.append(
            f"{split:<14}{counts['episodes']:>10}{counts['pairs']:>8}{counts['instructions']:>14}"
            f"{counts['frames_present']:>16}"
        )
    for split, counts in report["splits"].items():
        for reason, count in counts["rejects"].items():
            lines.append(f"  {split}: {count} rejected as {reason}")
    for split, counts in report["unusable_splits"].items():
        lines.append(
            f"{split}: {counts['trajectories']} trajectories, unusable (test splits have no plan): "
            + ", ".join(f"{reason} {count}" for reason, count in counts["rejects"].items())
        )
    manifest = report["manifest"]
    lines.append(
        f"manifest {manifest['path']}: {manifest['matching']} matching, {len(manifest['missing'])} missing, "
        f"{len(manifest['modified'])} modified, {len(manifest['unlisted'])} not in the manifest"
    )
    for kind in ("missing", "modified", "unlisted"):
        lines.extend(f"  {kind}: {episode}" for episode in manifest[kind][:20])
        if len(manifest[kind]) > 20:
            lines.append(f"  ... and {len(manifest[kind]) - 20} more {kind}")
    return "\n".join(lines)
