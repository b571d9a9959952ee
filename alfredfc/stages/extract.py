"""The extract stage: an episode's pick-and-place pair in, its target frame and its masked destination frame out
(``ExtractedPair``), or the reject line of an episode whose frames or masks cannot be used."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import cv2
import numpy as np

from alfredfc.alfred.frames import frame_path, load_frame
from alfredfc.alfred.records import Box, PickPlacePair
from alfredfc.alfred.rle import mask_box
from alfredfc.alfred.walk import EpisodeScan
from alfredfc.boxes import box_iou
from alfredfc.dataset.items import TypeMasks
from alfredfc.errors import EpisodeError, MaskUncertain
from alfredfc.recipe.build import MaskConfig, RegionsConfig
from alfredfc.stages import oracle
from alfredfc.stages.mask import after_place_receptacle, mask_placed_object
from alfredfc.stages.mask_inputs import MaskInputs, load_mask_inputs
from alfredfc.stages.rejects import reject_line

# below this box IoU with the receptacle in the after-place replay mask, the PutObject mask's box is not the
# destination frame's ground truth (issue 32; DATASHEET.md "Known deviations": every real placement measured >= 0.98)
DESTINATION_BOX_MIN_IOU = 0.9


@dataclass(frozen=True, eq=False)
class ExtractedPair:
    """One pair ready for detection: the target frame and the masked destination frame."""

    scan: EpisodeScan
    target: np.ndarray
    destination: np.ndarray
    mask_method: str
    mask_confidence: float  # as recorded (MaskedFrame.recorded_confidence)
    mask_uncertain: bool  # by the one rule (is_uncertain): kept only with mask.uncertain = "keep"
    oracle_boxes: tuple | None  # ((boxes, classes, type names) of the target frame, of the destination) for the oracle
    referent_boxes: list | None  # pick two, replayed: the target type's other object(s) in the target frame
    destination_box: Box  # the destination frame's ground truth (destination_truth)


TypeMaskSource = Callable[[np.ndarray, str], TypeMasks]  # a frame and a type: its detections' masks (mask.source)


def extract_or_reject(
    scan: EpisodeScan,
    mask: MaskConfig,
    regions: RegionsConfig,
    class_names: Sequence[str],
    type_masks: TypeMaskSource | None = None,
) -> ExtractedPair | dict:
    """The extracted pair, or the reject line of an episode whose frames or masks cannot be used."""
    try:
        return extract_pair(scan, mask, regions, class_names, type_masks)
    except MaskUncertain as error:
        return {**reject_line(scan, "mask", "mask_uncertain", error.message), "mask_confidence": error.confidence}
    except EpisodeError as error:
        return reject_line(scan, "extract", error.reason, error.message)
    except (cv2.error, ValueError) as error:  # frames or masks that decode but cannot be combined
        return reject_line(
            scan, "extract", "extract_failed", f"{scan.traj_path.parent}: {type(error).__name__}: {str(error).strip()}"
        )
    except OSError as error:  # a read the checks of alfred.files did not foresee: this episode's fault only
        return reject_line(
            scan, "extract", "unreadable", f"{error.filename or scan.traj_path.parent}: {error.strerror or error}"
        )


def extract_pair(
    scan: EpisodeScan,
    mask: MaskConfig,
    regions: RegionsConfig,
    class_names: Sequence[str],
    type_masks: TypeMaskSource | None = None,
) -> ExtractedPair:
    """Frames of the pair, the after-place frame with the placed object masked (by ``type_masks``' detections
    where given and no replay mask exists), and oracle boxes when asked."""
    pair: PickPlacePair = scan.pair
    inputs = load_mask_inputs(pair)
    detect = None if type_masks is None else partial(type_masks, object_type=pair.object_type)
    masked = mask_placed_object(inputs, fill=mask.fill, detect=detect)
    min_confidence = float(mask.min_confidence)
    uncertain = masked.uncertain(min_confidence)
    if uncertain and mask.uncertain == "reject":
        raise MaskUncertain(
            masked.confidence,
            f"{inputs.source}: {masked.method} mask confidence "
            f"{masked.confidence:.3f} < mask.min_confidence {min_confidence}",
        )
    oracle_boxes = None
    if regions.oracle:
        oracle_boxes = oracle.oracle_boxes(
            pair, inputs.replay, inputs.instance_mask, masked.object_mask, class_names, regions.oracle_min_area
        )
    # the target frame is the object's first pickup; in heat/cool/clean episodes the masking read the frames of the
    # second (pair.carry), so the first is read on its own
    target = (
        inputs.pickup_first
        if pair.carry.first_image == pair.pickup.first_image
        else load_frame(frame_path(pair.episode, pair.pickup.first_image))
    )
    return ExtractedPair(
        scan,
        target,
        masked.image,
        masked.method,
        masked.recorded_confidence,
        uncertain,
        oracle_boxes,
        oracle.referent_boxes(pair, inputs.replay, regions.oracle_min_area),
        destination_truth(pair, inputs),
    )


def destination_truth(pair: PickPlacePair, inputs: MaskInputs) -> Box:
    """The PutObject mask's box, recorded on the frame before the put; where a replay mask shows the receptacle in
    the after-place frame and the two boxes overlap at IoU < DESTINATION_BOX_MIN_IOU, the after-place box."""
    pixels = after_place_receptacle(inputs)
    if pixels is None:
        return pair.destination_box
    after = mask_box(pixels)
    if box_iou(np.asarray([pair.destination_box]), np.asarray([after]))[0, 0] >= DESTINATION_BOX_MIN_IOU:
        return pair.destination_box
    return after
