"""What a pair's masking reads: the four frames of its interaction blocks, the two interaction masks and, for a
replayed episode, the replay instance mask of the after-place view (``MaskInputs``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from alfredfc.alfred.frames import frame_path, load_frame
from alfredfc.alfred.pairs import PICK_TWO_TASK
from alfredfc.alfred.records import PickPlacePair
from alfredfc.alfred.replay import Replay, read_instance_mask, read_replay
from alfredfc.alfred.rle import decode_rle


@dataclass(frozen=True, eq=False)
class MaskInputs:
    """Frames are HxWx3 uint8 (300x300, any channel order as long as it is the same for all)."""

    after_place: np.ndarray  # last frame of the PutObject block
    put_block_first: np.ndarray  # first frame of the PutObject block: object held, same view as after_place
    receptacle_mask: np.ndarray  # bool, the decoded PutObject RLE (computed on put_block_first)
    pickup_first: np.ndarray | None = None  # first frame of the PickupObject block (the target frame)
    pickup_held: np.ndarray | None = None  # last frame of the PickupObject block: object held, same view
    pickup_mask: np.ndarray | None = None  # bool, the decoded PickupObject RLE (the object before the grasp)
    instance_mask: np.ndarray | None = None  # replay instance mask of the after-place frame, as cv2.imread gives it
    color_to_object_id: dict[tuple[int, int, int], str] | None = None
    placed_object_id: str | None = None  # the PutObject's objectId
    receptacle_id: str | None = None  # its receptacleObjectId: shown by the frame's instance mask when it fits
    # pick two: the pair's type, every object of which a replay mask fills (the placed one by type too: a replay's
    # ids need not be the trajectory's; in the second placement the first object sits on the receptacle as well)
    also_masked_type: str | None = None
    replay: Replay | None = None  # the episode's replay outputs, when the instance mask came from them
    source: str = ""  # what these frames are (episode or file), for error messages


def load_mask_inputs(pair: PickPlacePair, use_replay: bool = True) -> MaskInputs:
    """The frames the masking needs, read from the episode folder, and the replay instance mask of the after-place
    view when the episode was replayed (``read_replay``).

    Frames used: the first and last of the block of the PickupObject that carries the object to its put
    (``pair.carry``: the pair's own pickup, or in heat/cool/clean episodes the second one, measured better on real
    frames: DATASHEET.md "ALFRED-fc+"), the PutObject block's first and last.
    """
    episode = pair.episode
    replay = read_replay(episode.episode_dir) if use_replay else None
    return MaskInputs(
        after_place=load_frame(frame_path(episode, pair.put.last_image)),
        put_block_first=load_frame(frame_path(episode, pair.put.first_image)),
        receptacle_mask=decode_rle(pair.put.mask_rle),
        pickup_first=load_frame(frame_path(episode, pair.carry.first_image)),
        pickup_held=load_frame(frame_path(episode, pair.carry.last_image)),
        pickup_mask=decode_rle(pair.carry.mask_rle),
        instance_mask=read_instance_mask(replay.after(pair.put.low_idx)) if replay else None,
        color_to_object_id=replay.color_to_object_id if replay else None,
        placed_object_id=pair.put.object_id,
        receptacle_id=pair.put.receptacle_id,
        also_masked_type=pair.object_type if episode.task_type == PICK_TWO_TASK else None,
        replay=replay,
        source=str(replay.after(pair.put.low_idx) if replay else episode.episode_dir),
    )


def check_frames(inputs: MaskInputs) -> None:
    shape = inputs.after_place.shape
    frames = {
        "put_block_first": inputs.put_block_first,
        "pickup_first": inputs.pickup_first,
        "pickup_held": inputs.pickup_held,
    }
    for name, frame in frames.items():
        if frame is not None and frame.shape != shape:
            raise ValueError(f"{inputs.source}: {name} has shape {frame.shape}, after_place {shape}")
    for name in ("receptacle_mask", "pickup_mask"):
        mask = getattr(inputs, name)
        if mask is not None and (mask.shape != shape[:2] or mask.dtype != bool):
            raise ValueError(f"{inputs.source}: {name} must be bool {shape[:2]}, got {mask.dtype} {mask.shape}")
