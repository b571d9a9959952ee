"""The oracle's regions: every object of a frame's replay instance mask (``alfred/replay.py`` reads them).

The oracle region source takes every object visible in a frame's replay instance mask as a region: the upper bound
of what a detector could find, and a test aid whose regions are known exactly. The same masks give a pick-two
target frame's other object of the target type (``referent_boxes``), for any region source.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from alfredfc.alfred.pairs import PICK_TWO_TASK
from alfredfc.alfred.records import FRAME_SIZE, PickPlacePair
from alfredfc.alfred.replay import AUGMENTED_TRAJ, INSTANCE_MASKS, Replay, read_instance_mask
from alfredfc.alfred.rle import decode_rle, mask_box
from alfredfc.alfred.trajectory import object_type
from alfredfc.errors import EpisodeError


@dataclass(frozen=True, eq=False)
class ReplayFiles:
    instance_mask: np.ndarray  # HxWx3 as cv2.imread gives it (the colour keys' channel order)
    color_to_object_id: dict[tuple[int, int, int], str]


def instance_ids(replay: ReplayFiles) -> np.ndarray:
    """Per pixel of the 300x300 frame, the index into ``sorted(replay.color_to_object_id)`` (-1: unknown colour)."""
    mask = cv2.resize(replay.instance_mask, (FRAME_SIZE, FRAME_SIZE), interpolation=cv2.INTER_NEAREST)
    colors = sorted(replay.color_to_object_id)
    packed = (mask[..., 0].astype(np.int64) << 16) | (mask[..., 1].astype(np.int64) << 8) | mask[..., 2]
    keys = np.array([(r << 16) | (g << 8) | b for r, g, b in colors], dtype=np.int64)
    order = np.argsort(keys)
    position = np.searchsorted(keys[order], packed)
    position = np.clip(position, 0, len(keys) - 1)
    found = keys[order][position] == packed
    return np.where(found, order[position], -1)


def visible_objects(
    replay: ReplayFiles, hidden: np.ndarray | None, min_area: int, class_names: Sequence[str]
) -> tuple[np.ndarray, np.ndarray]:
    """Boxes [n,4] and classes [n] of every object with at least ``min_area`` visible pixels outside ``hidden``.

    Classes index ``class_names`` by the object's type (0 when the detector has no such class). Boxes are
    sorted by (y1, x1, object id) so the oracle's region order is deterministic.
    """
    boxes, types = visible_object_types(replay, hidden, min_area)
    return boxes, class_indexes(types, class_names)


def class_indexes(types: Sequence[str], class_names: Sequence[str]) -> np.ndarray:
    """Each ALFRED type's index into ``class_names`` (0 where the detector has no such class)."""
    index_of = {name: i for i, name in enumerate(class_names)}
    return np.array([index_of.get(name, 0) for name in types], dtype=np.int64)


def visible_object_types(replay: ReplayFiles, hidden: np.ndarray | None, min_area: int) -> tuple[np.ndarray, list]:
    """``visible_objects``' boxes with each object's ALFRED type name (what the type-embedding features name)."""
    ids = instance_ids(replay)
    if hidden is not None:
        ids = np.where(hidden, -1, ids)
    object_ids = [replay.color_to_object_id[c] for c in sorted(replay.color_to_object_id)]
    found = []
    for index in np.unique(ids[ids >= 0]):
        pixels = ids == index
        if int(pixels.sum()) < min_area:
            continue
        box = mask_box(pixels)
        found.append((box[1], box[0], object_ids[index], box, object_type(object_ids[index])))
    found.sort(key=lambda item: item[:3])
    boxes = np.array([item[3] for item in found], dtype=np.float32).reshape(-1, 4)
    return boxes, [item[4] for item in found]


def referent_boxes(pair: PickPlacePair, replay: Replay | None, min_area: int) -> list[list[float]] | None:
    """In a pick-two episode's target frame, the box of every other visible object of the target type (a true
    referent of "two X"); None where unknown (not pick two, or not replayed).

    Found without the replay's object ids, which need not be the trajectory's (the real pick-two trial's replay
    shows one bottle by a class colour, 'SprayBottle|class84', and gives the other's id to the wrong bottle): the
    target type's pixels of the instance mask before the PickupObject, less the PickupObject's own mask (grown by
    one pixel against edge misalignment), in connected parts of at least ``min_area`` pixels.
    """
    if pair.episode.task_type != PICK_TWO_TASK or replay is None:
        return None
    target = ReplayFiles(read_instance_mask(replay.before(pair.pickup.low_idx)), replay.color_to_object_id)
    ids = instance_ids(target)
    object_ids = [target.color_to_object_id[c] for c in sorted(target.color_to_object_id)]
    of_type = np.isin(ids, [i for i, name in enumerate(object_ids) if object_type(name) == pair.object_type])
    own = cv2.dilate(decode_rle(pair.pickup.mask_rle).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    count, labels, stats, _ = cv2.connectedComponentsWithStats((of_type & ~own).astype(np.uint8), connectivity=8)
    return [
        [float(v) for v in mask_box(labels == k)] for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= min_area
    ]


def oracle_boxes(
    pair: PickPlacePair,
    replay: Replay | None,
    destination_mask: np.ndarray | None,
    placed_object_mask: np.ndarray,
    class_names: Sequence[str],
    min_area: int,
) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Oracle regions of the target frame and of the masked destination frame (the placed object excluded):
    per frame (boxes, classes, ALFRED type names).

    ``replay`` and ``destination_mask`` are what the masking already read; the target frame's instance mask is
    the replay's view before the PickupObject, found through its own images list (``Replay.before``).
    """
    episode_dir = pair.episode.episode_dir
    if replay is None or destination_mask is None:
        raise EpisodeError(
            "missing_replay",
            f"{episode_dir}: neither {INSTANCE_MASKS}/ nor {AUGMENTED_TRAJ} is "
            "there; the oracle region source needs replayed episodes",
        )
    target = ReplayFiles(read_instance_mask(replay.before(pair.pickup.low_idx)), replay.color_to_object_id)
    destination = ReplayFiles(destination_mask, replay.color_to_object_id)
    frames = []
    for replay_files, hidden in ((target, None), (destination, placed_object_mask)):
        boxes, types = visible_object_types(replay_files, hidden, min_area)
        frames.append((boxes, class_indexes(types, class_names), types))
    return tuple(frames)
