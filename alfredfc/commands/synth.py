"""Write a synthetic ALFRED root (real layout and schema, rendered frames) for tests and demos."""

from __future__ import annotations

import argparse
from pathlib import Path

from alfredfc.recipe.flags import SEED, bounded


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="folder to write the root into")
    parser.add_argument("--episodes", type=bounded("episodes"), required=True, help="number of episodes")
    parser.add_argument("--seed", type=SEED, default=0, help="random seed; the same seed writes the same bytes")
    parser.add_argument(
        "--replay-masks",
        action="store_true",
        help="also write instance_masks/ and augmented_traj_data.json like ALFRED's replay",
    )
    parser.add_argument(
        "--task-types",
        type=_task_types,
        default=("pick_and_place_simple",),
        help="comma-separated placement task types, written in turn (default: %(default)s; "
        "alfredfc.synth.root.TASK_TYPES lists the six)",
    )
    parser.add_argument(
        "--no-time-delays",
        action="store_true",
        help="with --replay-masks: a replay run without --time_delays (one mask per low action)",
    )


def _task_types(text: str) -> tuple[str, ...]:
    from alfredfc.synth.root import TASK_TYPES

    types = tuple(t.strip() for t in text.split(",") if t.strip())
    unknown = [t for t in types if t not in TASK_TYPES]
    if unknown or not types:
        raise argparse.ArgumentTypeError(f"{text!r}: task types must be some of {', '.join(TASK_TYPES)}")
    return types


def run(args: argparse.Namespace) -> int:
    from alfredfc.errors import AlfredfcError
    from alfredfc.synth import generate_root

    if args.no_time_delays and not args.replay_masks:
        raise AlfredfcError("--no-time-delays describes the replay masks: give --replay-masks too")
    summary = generate_root(
        args.out,
        args.episodes,
        args.seed,
        replay_masks=args.replay_masks,
        time_delays=not args.no_time_delays,
        task_types=args.task_types,
    )
    counts: dict[str, int] = {}
    for episode in summary.episodes:
        counts[episode.alfred_split] = counts.get(episode.alfred_split, 0) + 1
    print(
        f"wrote {len(summary.episodes)} episodes to {summary.root}: "
        + ", ".join(f"{split} {n}" for split, n in sorted(counts.items()))
    )
    return 0
