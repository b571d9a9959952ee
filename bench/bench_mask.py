"""How close the estimated placed-object mask comes to the exact replay mask, on a synthetic root.

    python bench/bench_mask.py --episodes 40 --seed 0

Generates a synthetic ALFRED root with replay instance masks (alfredfc.synth), reads it with the real reader,
and prints the IoU of the estimate (without replay data) against the replay mask: mean, median, min, and how many
estimates found nothing. Target: mean IoU >= 0.8.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from alfredfc.alfred.records import EpisodeError
from alfredfc.alfred.walk import walk_episodes
from alfredfc.build.mask import estimate_mask, load_mask_inputs, replay_mask
from alfredfc.synth import generate_root


def mask_ious(root: Path, with_pickup_frames: bool) -> tuple[list[float], list[str]]:
    """IoU per usable episode (0 when the estimate finds nothing) and the ids of those not found."""
    ious, not_found = [], []
    for scan in walk_episodes(root):
        if scan.status != "ok":
            continue
        inputs = load_mask_inputs(scan.pair)
        if inputs.instance_mask is None:
            raise SystemExit(f"{scan.episode_id}: no replay instance mask; generate the root with replay masks")
        exact = replay_mask(inputs)
        estimate_inputs = replace(inputs, instance_mask=None)
        if not with_pickup_frames:
            estimate_inputs = replace(estimate_inputs, pickup_first=None, pickup_held=None)
        try:
            estimate = estimate_mask(estimate_inputs)
        except EpisodeError as error:
            if error.reason != "mask_not_found":
                raise
            ious.append(0.0)
            not_found.append(scan.episode_id)
            continue
        union = (exact | estimate).sum()
        ious.append(float((exact & estimate).sum() / union) if union else 1.0)
    return ious, not_found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--root", type=Path, help="use this synthetic root (with replay masks) instead of a new one")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        root = args.root
        if root is None:
            root = Path(scratch) / "alfred"
            generate_root(root, args.episodes, args.seed, replay_masks=True)
        means = {}
        for with_pickup in (True, False):
            ious, not_found = mask_ious(root, with_pickup)
            label = "with pickup frames" if with_pickup else "put block only"
            means[label] = np.mean(ious)
            print(f"{label:20s} episodes={len(ious)} mean_iou={np.mean(ious):.3f} median_iou={np.median(ious):.3f} "
                  f"min_iou={np.min(ious):.3f} not_found={len(not_found)}")
    print("summary: estimated-mask mean IoU " + ", ".join(f"{label} {iou:.3f}" for label, iou in means.items()))


if __name__ == "__main__":
    main()
