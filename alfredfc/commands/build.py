"""Build the ALFRED-fc dataset from an ALFRED root: pairs, masked frames, Faster R-CNN regions, labels, samples,
splits, manifest. Recipe values come from --recipe (default recipes/alfred-fc.toml); the flags below and
repeated --set section.key=value override them. An interrupted build resumes when rerun with the same arguments.
Scale-out: --num-shards N --shard-index I builds one shard (then `alfredfc merge`), or --distributed under torchrun
builds one shard per rank and merges on rank 0."""

from __future__ import annotations

import argparse
from pathlib import Path

from alfredfc.paths import DEFAULT_RECIPE
from alfredfc.recipe.build import FILLS, GROUP_BY
from alfredfc.recipe.classes import DETECTOR_FILE_FLAGS
from alfredfc.recipe.flags import COUNT, INDEX, THREADS, RecipeFlag, add_recipe_arguments
from alfredfc.region_sources import REGION_SOURCES

RECIPE_FLAGS = (
    RecipeFlag("--seed", "seed", {"type": int, "help": "seed of sampling and splitting"}),
    RecipeFlag(
        "--detector",
        "regions.source",
        {
            "choices": tuple(REGION_SOURCES),
            "help": "region source: the detector, or every object of the replay instance masks",
        },
    ),
    *DETECTOR_FILE_FLAGS,
    RecipeFlag(
        "--random-init-detector",
        "detector.random_init",
        {
            "action": "store_true",
            "default": None,
            "help": "a seeded random detector (tests and demos only: its regions mean nothing)",
        },
    ),
    RecipeFlag("--device", "detector.device", {"help": "cpu or cuda"}),
    RecipeFlag("--min-size", "detector.min_size", {"type": int, "help": "detector input size (shorter side, pixels)"}),
    RecipeFlag("--batch-size", "detector.batch_size", {"type": int, "help": "frames per detector forward pass"}),
    RecipeFlag("--mask-fill", "mask.fill", {"choices": FILLS, "help": "what replaces the placed object"}),
    RecipeFlag("--group-by", "split.group_by", {"choices": GROUP_BY, "help": "what no two splits may share"}),
)


def add_build_options(parser: argparse.ArgumentParser) -> None:
    """The recipe and run flags shared by ``build`` and ``demo``."""
    add_recipe_arguments(parser, DEFAULT_RECIPE, RECIPE_FLAGS)
    parser.add_argument("--threads", type=THREADS, help="torch CPU threads (default: torch's choice)")
    parser.add_argument(
        "--workers",
        type=THREADS,
        default=1,
        help="threads that decode and mask frames (default: %(default)s); the output is the same",
    )
    parser.add_argument("--limit", type=COUNT, help="use only the first N usable episodes (a quick try)")
    parser.add_argument("--force", action="store_true", help="replace the alfredfc output in a non-empty --out")
    parser.add_argument("--strict", action="store_true", help="exit 1 when any episode is rejected")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--alfred-root",
        type=Path,
        required=True,
        help="the ALFRED folder (holding full_2.1.0/ or json_2.1.0/, or one of those)",
    )
    parser.add_argument(
        "--follow-symlinks",
        action="store_true",
        help="read episodes through symlinks that leave the ALFRED root (default: reject them)",
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--num-shards", type=COUNT, help="split the build into N shards (with --shard-index)")
    parser.add_argument("--shard-index", type=INDEX, help="build only shard I (0..N-1); `alfredfc merge` joins them")
    parser.add_argument(
        "--distributed",
        action="store_true",
        help="under torchrun: shard RANK of WORLD_SIZE per process (cuda:LOCAL_RANK with "
        "--device cuda), rank 0 merges into --out",
    )
    add_build_options(parser)


def run_build(alfred_root: Path, args: argparse.Namespace):
    """Build and print the summary; returns the BuildSummary (the demo reuses this)."""
    import torch

    from alfredfc.recipe.build import BuildRecipe
    from alfredfc.recipe.flags import recipe_from_args
    from alfredfc.stages.pipeline import BuildRequest, ShardSummary, build
    from alfredfc.stages.shard import build_distributed

    recipe = recipe_from_args(args, BuildRecipe, RECIPE_FLAGS)
    if args.threads:
        torch.set_num_threads(args.threads)
    request = BuildRequest(
        alfred_root=alfred_root,
        out=args.out,
        recipe=recipe,
        limit=args.limit,
        force=args.force,
        strict=args.strict,
        workers=args.workers,
        follow_symlinks=getattr(args, "follow_symlinks", False),  # demo has no such flag
        shard=requested_shard(args),
    )
    summary = build_distributed(request) if getattr(args, "distributed", False) else build(request)
    print(format_shard_summary(summary) if isinstance(summary, ShardSummary) else format_summary(summary))
    return summary


def requested_shard(args: argparse.Namespace):
    """The Shard of --num-shards/--shard-index (both or neither; not with --distributed), or None."""
    from alfredfc.errors import BuildError
    from alfredfc.stages.pipeline import Shard

    count, index = getattr(args, "num_shards", None), getattr(args, "shard_index", None)
    if count is None and index is None:
        return None
    if count is None or index is None:
        raise BuildError("--num-shards and --shard-index go together")
    if getattr(args, "distributed", False):
        raise BuildError("--distributed picks the shard from torchrun's RANK; drop --num-shards/--shard-index")
    return Shard(index, count)


def format_shard_summary(summary) -> str:
    shard = summary.shard
    lines = [
        (
            f"ALFRED-fc shard {shard.index} of {shard.count} in {summary.out}: {summary.chunks} of "
            f"{summary.total_chunks} chunks done ({summary.resumed_chunks} from earlier work); join the shards "
            "with `alfredfc merge --out OUT SHARD_DIR...`"
        )
    ]
    if summary.seconds:
        lines.append("stage seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in summary.seconds.items()))
    return "\n".join(lines)


def format_summary(summary) -> str:
    from alfredfc.dataset.kinds import NEGATIVE_KINDS

    widths = {kind: max(6, len(kind.column) + 1) for kind in NEGATIVE_KINDS}
    lines = [f"ALFRED-fc build in {summary.out}: {summary.pairs} image pairs"]
    if summary.resumed_chunks:
        lines.append(f"resumed: {summary.resumed_chunks} chunk(s) of earlier work reused")
    lines.append(
        f"{'split':<6} {'samples':>8} {'pos':>6} {'neg':>6} "
        + "".join(f"{kind.column:>{width}} " for kind, width in widths.items())
        + f"{'short':>6}"
    )
    for split, counts in summary.counts.items():
        lines.append(
            f"{split:<6} {counts['samples']:>8} {counts['positives']:>6} {counts['negatives']:>6} "
            + "".join(f"{counts[kind.count_key]:>{width}} " for kind, width in widths.items())
            + f"{summary.shortfalls[split]:>6}"
        )
    recall = ", ".join(f"{frame} {share:.1%}" for frame, share in summary.recall.items())
    lines.append(f"ground truth found at IoU >= positive threshold: {recall}")
    if summary.masks:
        from alfredfc.stages.mask_summary import format_confidence_summary

        lines.append(format_confidence_summary(summary.masks, summary.rejects.get("mask_uncertain", 0)))
    if summary.rejects:
        reasons = ", ".join(f"{reason} {n}" for reason, n in sorted(summary.rejects.items()))
        lines.append(
            f"warning: {sum(summary.rejects.values())} episode(s) not in the dataset ({reasons}); "
            f"see {summary.out / 'rejects.jsonl'}"
        )
    if summary.seconds:
        lines.append("stage seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in summary.seconds.items()))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    run_build(args.alfred_root, args)
    return 0
