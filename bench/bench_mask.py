"""How close the estimated placed-object mask comes to the truth: on real AI2-THOR frames and on a synthetic root.

    python bench/bench_mask.py --episodes 40 --seed 0

Real: every placement (PickupObject -> PutObject of the same object) of the trials of
../shared/alfred-real-pixels, estimated without the replay files and scored against ``truth_mask``; the replay
mask is scored against ``truth_mask_nearest`` (what a replay reader gives: IoU 1.0 when exact). Then the image
pairs a build makes of those trials (alfred.pairs: first pickup to last put), their estimate made with the held
region of the pickup block a build uses (``carry``: the last pickup before the put) and of the pair's first pickup.
Last, for the pick-two trial: the other object of the target type ("two X": a true referent too) as the replay
shows it, in each pair's target frame and in its after-place frame, and what the build's replay mask leaves of it.
Synthetic: a generated root with replay instance masks, the estimate scored against the replay mask. Each line gives
IoU and the measured confidence; ``kept`` are the estimates at or above mask.min_confidence (the recipe's, or
--min-confidence), the others are what a build rejects as mask_uncertain. Targets: mean IoU >= 0.8 over the kept
masks, none kept whose placed object is still more than half visible.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from alfredfc.alfred.frames import frames_dir
from alfredfc.alfred.pairs import find_placements, placement_pairs
from alfredfc.alfred.replay import read_instance_mask, read_replay
from alfredfc.alfred.rle import decode_rle
from alfredfc.alfred.trajectory import read_episode
from alfredfc.alfred.walk import walk_episodes
from alfredfc.errors import EpisodeError
from alfredfc.paths import DEFAULT_RECIPE
from alfredfc.recipe import load_recipe
from alfredfc.recipe.build import BuildRecipe
from alfredfc.stages.mask import is_uncertain, recorded, replay_mask
from alfredfc.stages.mask_estimate import estimate_mask
from alfredfc.stages.mask_inputs import load_mask_inputs
from alfredfc.synth import generate_root

REAL_PIXELS = Path(__file__).resolve().parents[2] / "shared" / "alfred-real-pixels"


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 1.0


def score(inputs, truth: np.ndarray) -> dict:
    """IoU, confidence and the share of the true object left visible, of the estimate of ``inputs``."""
    try:
        estimate = estimate_mask(inputs)
    except EpisodeError as error:
        if error.reason != "mask_not_found":
            raise
        return {"iou": 0.0, "confidence": 0.0, "visible": 1.0, "found": False}
    visible = float((truth & ~estimate.mask).sum() / truth.sum()) if truth.any() else 0.0
    return {"iou": iou(estimate.mask, truth), "confidence": estimate.confidence, "visible": visible, "found": True}


def real_rows(real: Path) -> list[dict]:
    """One row per placement of the real trials: estimate (no replay files) and replay against the truth."""
    truth_dir = real / "realpix_truth"
    rows = []
    for entry in json.loads((truth_dir / "truth.json").read_text())["episodes"]:
        split, task_dir, trial_dir = entry["episode"].split("/")
        episode = read_episode(real / "full_2.1.0" / entry["episode"] / "traj_data.json", split, task_dir, trial_dir)
        by_put = {pair.put.low_idx: pair for pair in placement_pairs(episode, frames_dir(episode))}
        for put in entry["puts"]:
            pair = by_put[put["put_low_idx"]]
            truth = cv2.imread(str(truth_dir / put["truth_mask"]), cv2.IMREAD_GRAYSCALE) > 127
            row = score(load_mask_inputs(pair, use_replay=False), truth)
            row["replay_iou"], row["replay_error"], row["replay_by"] = None, "no_replay_files", "id"
            with_replay = load_mask_inputs(pair)
            if with_replay.instance_mask is not None and "truth_mask_nearest" in put:
                nearest = cv2.imread(str(truth_dir / put["truth_mask_nearest"]), cv2.IMREAD_GRAYSCALE) > 127
                try:
                    # the placed object alone (pick two also fills the first object: its own pick-two line)
                    row["replay_iou"] = iou(replay_mask(replace(with_replay, also_masked_type=None)), nearest)
                except EpisodeError as error:  # the replay's colour table lacks this object's id
                    row["replay_error"] = error.reason
                    if with_replay.also_masked_type:  # pick two: the build's mask, by the pair's type
                        row["replay_iou"], row["replay_by"] = iou(replay_mask(with_replay), nearest), "type"
            row["name"] = f"{trial_dir} {put['object_type']}->{put['receptacle_type']} (put {put['put_low_idx']})"
            rows.append(row)
    return rows


def pair_rows(real: Path) -> list[str]:
    """Per image pair of the real trials: the estimate with the carry block's held region and with the first
    pickup's (the same block where the object is picked up once)."""
    truth_dir = real / "realpix_truth"
    lines = []
    for entry in json.loads((truth_dir / "truth.json").read_text())["episodes"]:
        split, task_dir, trial_dir = entry["episode"].split("/")
        episode = read_episode(real / "full_2.1.0" / entry["episode"] / "traj_data.json", split, task_dir, trial_dir)
        truths = {put["put_low_idx"]: put for put in entry["puts"]}
        for pair in find_placements(episode, frames_dir(episode)):
            if pair.put.low_idx not in truths:  # a sample of the real frames (tests/fixtures) lacks some
                lines.append(f"pair  {task_dir.split('-')[0]:31s} placement {pair.placement}: no truth in this sample")
                continue
            truth = cv2.imread(str(truth_dir / truths[pair.put.low_idx]["truth_mask"]), cv2.IMREAD_GRAYSCALE) > 127
            try:
                carry, first = [
                    score(load_mask_inputs(replace(pair, carry=held), use_replay=False), truth)
                    for held in (pair.carry, pair.pickup)
                ]
            except EpisodeError as error:  # a sample of the real frames (tests/fixtures) lacks some
                lines.append(f"pair  {task_dir.split('-')[0]:31s} placement {pair.placement}: {error.reason}")
                continue
            lines.append(
                f"pair  {task_dir.split('-')[0]:31s} placement {pair.placement} "
                f"{pair.object_type}->{pair.receptacle_type:12s} carry block (low {pair.carry.low_idx}): "
                f"iou={carry['iou']:.3f} confidence={carry['confidence']:.2f}   first pickup block "
                f"(low {pair.pickup.low_idx}): iou={first['iou']:.3f} confidence={first['confidence']:.2f}"
            )
    return lines


def pick_two_rows(real: Path) -> list[str]:
    """Pixels (300x300) of the target type's other objects in each pick-two pair's target frame (outside its own
    pickup mask) and after-place frame (outside the placed object's replay colour)."""
    lines = []
    for traj in sorted((real / "full_2.1.0").glob("*/pick_two_obj_and_place-*/*/traj_data.json")):
        episode = read_episode(traj, *traj.parts[-4:-1])
        replay = read_replay(episode.episode_dir)
        if replay is None:  # a sample of the real frames (tests/fixtures) without the replay files
            lines.append(f"pick-two {traj.parent.name}: no replay files in this sample")
            continue
        for pair in find_placements(episode, frames_dir(episode)):
            ids = {i for i, t in replay.color_to_object_id.items() if t.split("|")[0] == pair.object_type}
            own = {c for c in ids if replay.color_to_object_id[c] == pair.put.object_id}

            def pixels(path, colours):
                instance = read_instance_mask(path)
                hit = np.zeros(instance.shape[:2], bool)
                for colour in colours:
                    hit |= np.all(instance == np.asarray(colour, instance.dtype), axis=2)
                return cv2.resize(hit.astype(np.uint8), (300, 300), interpolation=cv2.INTER_NEAREST).astype(bool)

            if not replay.before(pair.pickup.low_idx).is_file() or not replay.after(pair.put.low_idx).is_file():
                lines.append(f"pick-two placement {pair.placement}: replay masks not in this sample")
                continue
            grasped = cv2.dilate(decode_rle(pair.pickup.mask_rle).astype(np.uint8), np.ones((5, 5), np.uint8))
            before = pixels(replay.before(pair.pickup.low_idx), ids) & ~grasped.astype(bool)
            after = (
                str(int(pixels(replay.after(pair.put.low_idx), ids - own).sum()))
                if own
                else "n/a (the replay gives the placed object no colour of its own)"
            )
            try:  # what the build's replay mask leaves of them (it fills the type in a second placement)
                left = pixels(replay.after(pair.put.low_idx), ids) & ~replay_mask(load_mask_inputs(pair))
                left = str(int(left.sum()))
            except EpisodeError as error:
                left = f"n/a ({error.reason})"
            lines.append(
                f"pick-two placement {pair.placement} ({pair.object_type}): other {pair.object_type} "
                f"pixels in the target frame {int(before.sum())}, in the after-place frame {after}, left "
                f"there by the build's replay mask {left}"
            )
    return lines


def synthetic_rows(root: Path, with_pickup_frames: bool) -> list[dict]:
    rows = []
    for scan in walk_episodes(root):
        if scan.status != "ok":
            continue
        inputs = load_mask_inputs(scan.pair)
        if inputs.instance_mask is None:
            raise SystemExit(f"{scan.episode_id}: no replay instance mask; generate the root with replay masks")
        estimate_inputs = replace(inputs, instance_mask=None)
        if not with_pickup_frames:
            estimate_inputs = replace(estimate_inputs, pickup_first=None, pickup_held=None)
        rows.append({**score(estimate_inputs, replay_mask(inputs)), "name": scan.episode_id})
    return rows


def is_kept(row: dict, min_confidence: float) -> bool:
    """What a build keeps (``mask.uncertain = "reject"``): a mask found, and certain by the build's rule."""
    return row["found"] and not is_uncertain(recorded(row["confidence"]), min_confidence)


def kept_mean(rows: list[dict], min_confidence: float) -> str:
    kept = [row["iou"] for row in rows if is_kept(row, min_confidence)]
    return f"{np.mean(kept):.3f}" if kept else "-"


def summarise(label: str, rows: list[dict], min_confidence: float) -> str:
    kept = [row for row in rows if is_kept(row, min_confidence)]
    return (
        f"{label:30s} placements={len(rows)} mean_iou_all={np.mean([row['iou'] for row in rows]):.3f} "
        f"kept={len(kept)} mean_iou_kept={kept_mean(rows, min_confidence)} "
        f"rejected_uncertain={sum(row['found'] and not is_kept(row, min_confidence) for row in rows)} "
        f"not_found={sum(not row['found'] for row in rows)} "
        f"kept_still_half_visible={sum(row['visible'] > 0.5 for row in kept)}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--root", type=Path, help="use this synthetic root (with replay masks) instead of a new one")
    parser.add_argument("--real", type=Path, default=REAL_PIXELS, help="the real frames (default: %(default)s)")
    parser.add_argument(
        "--min-confidence", type=float, default=float(load_recipe(DEFAULT_RECIPE, BuildRecipe).mask.min_confidence)
    )
    args = parser.parse_args()
    summaries, means = [], {}
    if args.real.is_dir():
        rows = real_rows(args.real)
        means["real"] = kept_mean(rows, args.min_confidence)
        for row in rows:
            kept = "kept" if is_kept(row, args.min_confidence) else "REJECTED"
            replay = (
                f"{row['replay_iou']:.3f} (by {row['replay_by']})"
                if row["replay_iou"] is not None
                else row["replay_error"]
            )
            print(
                f"real  {row['name']:90s} iou={row['iou']:.3f} confidence={row['confidence']:.2f} {kept:8s} "
                f"still_visible={row['visible']:.2f} replay_iou={replay}"
            )
        summaries.append(summarise("real frames, estimated", rows, args.min_confidence))
        print("\n".join(pair_rows(args.real) + pick_two_rows(args.real)))
        replayed = [row["replay_iou"] for row in rows if row["replay_iou"] is not None]
        if replayed:
            summaries.append(
                f"{'real frames, replay':30s} placements={len(replayed)} "
                f"mean_iou={np.mean(replayed):.3f} (not replayed: {len(rows) - len(replayed)})"
            )
    else:
        print(f"{args.real}: not found, real frames skipped")
    with tempfile.TemporaryDirectory() as scratch:
        root = args.root
        if root is None:
            root = Path(scratch) / "alfred"
            generate_root(root, args.episodes, args.seed, replay_masks=True)
        for with_pickup in (True, False):
            label = "synthetic, with pickup frames" if with_pickup else "synthetic, put block only"
            rows = synthetic_rows(root, with_pickup)
            means[label.removeprefix("synthetic, ")] = kept_mean(rows, args.min_confidence)
            summaries.append(summarise(label, rows, args.min_confidence))
    print(f"min_confidence {args.min_confidence}")
    print("\n".join(summaries))
    print("summary: estimated-mask mean IoU of the kept masks: " + ", ".join(f"{k} {v}" for k, v in means.items()))


if __name__ == "__main__":
    main()
