"""Remove the placed target object from the after-place frame, and say how sure the estimate is.

The after-place frame (last frame of the PutObject block) shows the target on the destination; the dataset wants
the destination alone, so the target's pixels are filled.

Two ways to find them:

- ``replay`` (exact, confidence 1.0): ALFRED's ``gen/scripts/augment_trajectories.py`` writes instance masks; the
  target is the colour whose ``objectID`` in ``scene.color_to_object_type`` is the PutObject's ``objectId``. The
  replay's frame is found through ``augmented_traj_data.json``'s own images list (``alfred/replay.py``), not by the
  raw frame's name.
- ``estimated``: from the raw frames and the two interaction masks, with a measured confidence
  (``stages/mask_estimate.py``: each rule and what the real AI2-THOR frames showed).
- ``detected`` (``mask.source = "detector"``, a Mask R-CNN weights file): where the estimate would be used, the mask
  of the detection of the placed object's type that the receptacle box and the estimate agree on, its score as the
  confidence (``stages/mask_detected.py``).

In a pick-two episode a replay mask fills every object of the pair's type, the placed one included
(``MaskInputs.also_masked_type``): in the second placement the first object already sits on the receptacle, and a
replay's object ids need not be the trajectory's (``stages/oracle.py referent_boxes``; the real pick-two replays
give the first placement's object the colour keyed to the second's id, so by id it has none). The estimate cannot
(it knows only the object whose interaction masks it reads), so the first object stays visible in the second
placement: DATASHEET.md "ALFRED-fc+".

What the stage reads is ``stages/mask_inputs.py``; how the pixels are filled, ``stages/mask_fill.py``. An estimate's
confidence is recorded rounded to ``CONFIDENCE_DIGITS``, and ``is_uncertain`` is the one rule, applied to that
recorded value, by which a pair is rejected (``mask.uncertain = "reject"``) or flagged ``mask_uncertain``, and by
which ``validate`` checks the flag.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from alfredfc.alfred.trajectory import object_type
from alfredfc.dataset.format import DETECTED_MASK, ESTIMATED_MASK, REPLAY_MASK
from alfredfc.dataset.items import TypeMasks
from alfredfc.errors import EpisodeError
from alfredfc.recipe.build import FILLS
from alfredfc.stages.mask_detected import detected_mask
from alfredfc.stages.mask_estimate import estimate_mask
from alfredfc.stages.mask_fill import fill_region
from alfredfc.stages.mask_inputs import MaskInputs, check_frames

CONFIDENCE_DIGITS = 4  # pairs.jsonl records an estimate's confidence rounded to these decimals


@dataclass(frozen=True, eq=False)
class MaskedFrame:
    image: np.ndarray  # after_place with object_mask filled
    object_mask: np.ndarray  # bool HxW
    method: str  # one of dataset.format.MASK_METHODS
    fill: str
    confidence: float  # 1.0 for replay masks (exact); MaskEstimate.confidence for estimates; a detection's score

    @property
    def recorded_confidence(self) -> float:
        return recorded(self.confidence)

    def uncertain(self, min_confidence: float) -> bool:
        return is_uncertain(self.recorded_confidence, min_confidence)


def recorded(confidence: float) -> float:
    """A confidence as pairs.jsonl records it, and as the mask-uncertain rule reads it."""
    return round(confidence, CONFIDENCE_DIGITS)


def is_uncertain(recorded_confidence: float, min_confidence: float) -> bool:
    """The mask-uncertain rule, on the confidence as recorded (``MaskedFrame.recorded_confidence``, pairs.jsonl)."""
    return recorded_confidence < min_confidence


def mask_placed_object(
    inputs: MaskInputs, fill: str = "zeros", detect: Callable[[np.ndarray], TypeMasks] | None = None
) -> MaskedFrame:
    """The after-place frame with the placed object filled; exact when an instance mask is given; with ``detect``
    (the after-place frame's detections of the placed object's type) the detected mask replaces the estimate's.

    EpisodeError 'mask_not_found' when the estimate finds no placed object or the replay colours lack its id,
    'mask_not_detected' when no detection agrees with the estimate.
    """
    if fill not in FILLS:
        raise ValueError(f"fill must be one of {FILLS}, got {fill!r}")
    check_frames(inputs)
    if inputs.instance_mask is not None:
        object_mask, method, confidence = replay_mask(inputs), REPLAY_MASK, 1.0
    elif detect is None:
        estimate = estimate_mask(inputs)
        object_mask, method, confidence = estimate.mask, ESTIMATED_MASK, estimate.confidence
    else:
        object_mask, confidence = detected_mask(inputs, estimate_mask(inputs).mask, detect(inputs.after_place))
        method = DETECTED_MASK
    return MaskedFrame(fill_region(inputs.after_place, object_mask, fill), object_mask, method, fill, confidence)


def replay_mask(inputs: MaskInputs) -> np.ndarray:
    """Pixels of the instance mask whose colour maps to ``placed_object_id``, resized nearest to the frame size.

    An empty mask is returned as is (the object is then not visible in the after-place frame), but only from an
    instance mask that shows the receptacle the PutObject mask shows: one that does not is not this frame's
    ('bad_instance_mask'), and masking with it would leave the placed object in the image.
    """
    if inputs.color_to_object_id is None or inputs.placed_object_id is None:
        raise ValueError(f"{inputs.source}: an instance mask needs color_to_object_id and placed_object_id")
    colors = [
        color
        for color, object_id in inputs.color_to_object_id.items()
        if object_id == inputs.placed_object_id or object_type(object_id) == inputs.also_masked_type
    ]  # pick two: every "X", the placed one by its type too
    if not colors:
        raise EpisodeError(
            "mask_not_found", f"{inputs.source}: no instance colour has objectID {inputs.placed_object_id}"
        )
    instance = _at_frame_size(inputs)
    mask = _colour_pixels(instance, colors)
    if inputs.receptacle_id is not None:
        shown = [c for c, object_id in inputs.color_to_object_id.items() if object_id == inputs.receptacle_id]
        if not _colour_pixels(instance, shown).any():
            raise EpisodeError(
                "bad_instance_mask",
                f"{inputs.source}: no pixel has the colour of the receptacle "
                f"{inputs.receptacle_id} (not this frame's instance mask?)",
            )
    return mask


def after_place_receptacle(inputs: MaskInputs) -> np.ndarray | None:
    """The receptacle's pixels in the after-place frame's instance mask (by its id), None without a replay or where
    none shows: the destination frame's own view of it, where the PutObject mask was recorded on the frame before
    the put, part of it hidden by the held object."""
    if inputs.instance_mask is None or inputs.color_to_object_id is None or inputs.receptacle_id is None:
        return None
    colors = [c for c, object_id in inputs.color_to_object_id.items() if object_id == inputs.receptacle_id]
    pixels = _colour_pixels(_at_frame_size(inputs), colors)
    return pixels if pixels.any() else None


def _at_frame_size(inputs: MaskInputs) -> np.ndarray:
    height, width = inputs.after_place.shape[:2]
    instance = inputs.instance_mask
    if instance.shape[:2] != (height, width):
        instance = cv2.resize(instance, (width, height), interpolation=cv2.INTER_NEAREST)
    return instance


def _colour_pixels(instance: np.ndarray, colors) -> np.ndarray:
    mask = np.zeros(instance.shape[:2], dtype=bool)
    for color in colors:
        mask |= np.all(instance == np.asarray(color, dtype=instance.dtype), axis=2)
    return mask
