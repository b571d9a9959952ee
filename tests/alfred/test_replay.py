"""Replay outputs paired with raw frames through the replay's own images list (alfredfc/alfred/replay.py).

A replay run without ``--time_delays`` saves one frame per low action, so its mask numbers are not the raw frames';
the detector's training boxes must still lie on their objects in the raw frame they are trained with. Proven on a
synthetic replay written that way (``synth --no-time-delays``) against the same root's time-delay masks, which are
drawn from the raw frames' own labels, and on the real trials of ../shared/alfred-real-pixels rewritten to the
layout their replay saved (one frame per action).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import SHARED, needs_shared

from alfredfc.alfred.replay import AUGMENTED_TRAJ, INSTANCE_MASKS, TRAILING_FRAMES, read_instance_mask, read_replay
from alfredfc.alfred.rle import decode_rle
from alfredfc.alfred.types import ALFRED_TYPES
from alfredfc.alfred.walk import walk_episodes
from alfredfc.cli import main
from alfredfc.detector.dataset import detection_frames, frame_targets, usable_scans
from alfredfc.stages.mask import mask_placed_object
from alfredfc.stages.mask_inputs import load_mask_inputs
from alfredfc.stages.oracle import ReplayFiles, oracle_boxes, visible_objects
from alfredfc.synth import generate_root

NAMES = ("__background__", *ALFRED_TYPES)
MIN_AREA = 16
SPLITS = ("train", "valid_seen", "valid_unseen")
SHARED_REAL = SHARED / "alfred-real-pixels"
REAL_TASK_TYPES = ("pick_two_obj_and_place", "pick_heat_then_place_in_recep", "pick_clean_then_place_in_recep")


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    """The same 4 synthetic episodes (same raw frames) with a time-delay replay and with one frame per action."""
    folder = tmp_path_factory.mktemp("replays")
    generate_root(folder / "delays", 4, seed=3, replay_masks=True)
    generate_root(folder / "per_action", 4, seed=3, replay_masks=True, time_delays=False)
    return folder / "delays", folder / "per_action"


def _scans(root: Path, task_types=("pick_and_place_simple",)):
    return usable_scans(root, SPLITS, task_types)


def _truth(aligned_dir: Path, image_name: str, colours) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of the objects in a raw frame, from the aligned (time-delay) mask of that very frame."""
    mask = read_instance_mask(aligned_dir / INSTANCE_MASKS / f"{Path(image_name).stem}.png")
    return visible_objects(ReplayFiles(mask, colours), None, MIN_AREA, NAMES)


def _boxes_by_label(boxes, labels) -> list:
    return sorted((int(label), tuple(float(v) for v in box)) for box, label in zip(boxes, labels) if label > 0)


def test_synth_without_time_delays_saves_one_frame_per_action(roots):
    _, per_action = roots
    for scan in _scans(per_action):
        episode = scan.pair.episode
        actions = len(json.loads(episode.traj_path.read_text())["plan"]["low_actions"])
        replay = read_replay(episode.episode_dir)
        assert replay.low_indices == tuple(range(actions))
        assert len(list((episode.episode_dir / INSTANCE_MASKS).iterdir())) == actions + TRAILING_FRAMES
        assert len(episode.image_names) > actions  # the raw download keeps several frames per action


def test_detector_boxes_lie_on_their_objects_in_their_frames_without_time_delays(roots):
    delays, per_action = roots
    aligned = {scan.episode_id: scan.pair.episode.episode_dir for scan in _scans(delays)}
    frames = detection_frames(_scans(per_action), frame_stride=1)
    by_episode: dict[str, set[int]] = {}
    misplaced_by_raw_index = 0
    for frame in frames:
        episode_dir = aligned[frame.episode_id]
        image_name = frame.image_path.with_suffix(".png").name
        targets = frame_targets(frame, NAMES, MIN_AREA)
        truth = _truth(episode_dir, image_name, frame.replay.color_to_object_id)
        assert _boxes_by_label(targets.boxes, targets.labels) == _boxes_by_label(*truth), frame.image_path
        assert len(targets.boxes)
        by_episode.setdefault(frame.episode_id, set()).add(frame.image_index)
        same_number = frame.episode_dir / INSTANCE_MASKS / image_name  # the old rule: the raw frame's own number
        if same_number.is_file():
            old = visible_objects(
                ReplayFiles(read_instance_mask(same_number), frame.replay.color_to_object_id), None, MIN_AREA, NAMES
            )
            misplaced_by_raw_index += _boxes_by_label(*old) != _boxes_by_label(*truth)
    assert misplaced_by_raw_index > 0  # pairing by raw index would have trained on other frames' boxes
    for scan in _scans(per_action):  # every episode, with the pair's two frames among its detection frames
        assert {scan.pair.target_image_index, scan.pair.destination_image_index} <= by_episode[scan.episode_id]


def test_time_delay_replay_pairs_every_strided_frame(roots):
    delays, _ = roots
    scans = _scans(delays)
    frames = detection_frames(scans, frame_stride=5)
    for scan in scans:
        expected = set(range(0, len(scan.pair.episode.image_names), 5))
        expected |= {scan.pair.target_image_index, scan.pair.destination_image_index}
        assert {f.image_index for f in frames if f.episode_id == scan.episode_id} == expected
    for frame in frames:
        assert frame.mask_path.name == frame.image_path.with_suffix(".png").name


def test_build_masks_and_oracle_regions_agree_between_the_two_replays(roots):
    delays, per_action = roots
    for one, other in zip(_scans(delays), _scans(per_action)):
        results = []
        for scan in (one, other):
            inputs = load_mask_inputs(scan.pair)
            masked = mask_placed_object(inputs)
            regions = oracle_boxes(scan.pair, inputs.replay, inputs.instance_mask, masked.object_mask, NAMES, MIN_AREA)
            results.append((masked.method, masked.object_mask, regions))
        (method, mask, regions), (method2, mask2, regions2) = results
        assert method == method2 == "replay" and mask.any() and np.array_equal(mask, mask2)
        for (boxes, labels, types), (boxes2, labels2, types2) in zip(regions, regions2):
            assert np.array_equal(boxes, boxes2) and np.array_equal(labels, labels2) and types == types2


def test_half_replayed_episode_is_left_out_and_named(roots, tmp_path, capsys):
    _, per_action = roots
    root = tmp_path / "root"
    shutil.copytree(per_action, root)
    scans = _scans(root)
    (scans[0].pair.episode.episode_dir / AUGMENTED_TRAJ).unlink()
    frames = detection_frames(scans, frame_stride=5)
    assert frames and scans[0].episode_id not in {f.episode_id for f in frames}
    err = capsys.readouterr().err
    assert scans[0].episode_id in err and "missing_replay" in err


def test_synth_cli_no_time_delays_needs_replay_masks(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "r"), "--episodes", "1", "--no-time-delays"]) == 1
    assert "--replay-masks" in capsys.readouterr().err


def _per_action_copy(trial: Path, out: Path) -> None:
    """A real trial in the layout its replay saved: one mask per low action (the view before it: raw image 2k of
    the converted layout) and ten of the final state, with an images list of one entry per action."""
    shutil.copytree(trial, out, ignore=shutil.ignore_patterns(INSTANCE_MASKS))
    augmented = json.loads((trial / AUGMENTED_TRAJ).read_text())
    actions = augmented["plan"]["low_actions"]
    (out / INSTANCE_MASKS).mkdir()
    for k in range(len(actions) + TRAILING_FRAMES):
        source = 2 * k if k < len(actions) else 2 * len(actions) - 1
        shutil.copyfile(trial / INSTANCE_MASKS / f"{source:09d}.png", out / INSTANCE_MASKS / f"{k:09d}.png")
    augmented["images"] = [
        {"high_idx": a["high_idx"], "image_name": f"{k:09d}.png", "low_idx": k} for k, a in enumerate(actions)
    ]
    (out / AUGMENTED_TRAJ).write_text(json.dumps(augmented))


@needs_shared("alfred-real-pixels")
def test_real_trials_without_time_delays_train_on_boxes_of_their_own_frames(tmp_path):
    source = SHARED_REAL / "full_2.1.0"
    for trial in sorted({scan.traj_path.parent for scan in walk_episodes(SHARED_REAL, SPLITS, REAL_TASK_TYPES)}):
        _per_action_copy(trial, tmp_path / "full_2.1.0" / trial.relative_to(source))
    real, rewritten = _scans(SHARED_REAL, REAL_TASK_TYPES), _scans(tmp_path, REAL_TASK_TYPES)
    assert len({s.episode_id for s in real}) == len({s.episode_id for s in rewritten}) == 3
    aligned = {scan.episode_id: scan.pair.episode for scan in real}
    frames = detection_frames(rewritten, frame_stride=1)
    checked_interactions = 0
    for frame in frames:
        episode = aligned[frame.episode_id]
        targets = frame_targets(frame, NAMES, MIN_AREA)
        image_name = episode.image_names[frame.image_index]
        truth = _truth(episode.episode_dir, image_name, frame.replay.color_to_object_id)
        assert _boxes_by_label(targets.boxes, targets.labels) == _boxes_by_label(*truth), frame.image_path
        for interaction in episode.interactions:  # the trajectory's own mask of the object, taken in this frame
            if interaction.first_image != frame.image_index or interaction.object_type not in NAMES:
                continue
            if interaction.action == "PutObject":
                continue  # its mask is the receptacle's
            label = NAMES.index(interaction.object_type)
            pixels = np.argwhere(decode_rle(interaction.mask_rle))  # (row, col)
            boxes = targets.boxes[targets.labels == label]
            inside = [
                ((pixels[:, 1] >= x1) & (pixels[:, 1] < x2) & (pixels[:, 0] >= y1) & (pixels[:, 0] < y2)).mean()
                for x1, y1, x2, y2 in boxes
            ]
            assert max(inside, default=0.0) >= 0.9, (frame.image_path, interaction.object_type)
            checked_interactions += 1
    assert checked_interactions >= 7  # at least the seven pickups of the seven placements
    for scan in rewritten:
        indices = {f.image_index for f in frames if f.episode_id == scan.episode_id}
        assert {scan.pair.target_image_index, scan.pair.destination_image_index} <= indices
