"""The ``detector`` mask source (``mask.source = "detector"``): the placed object's pixels from a Mask R-CNN file's
mask of the target's type in the after-place frame, where no replay mask exists.

Of the detections of the placed object's type (``TypeMasks``: labels read through the weights' class names), the one
taken is the one the put and the estimate agree on: its box meets the PutObject mask's box (the receptacle the
object was put on) and its mask overlaps the estimate's (``stages/mask_estimate.py``); of several, the one that
overlaps the estimate most (IoU), then the higher score. Its confidence is the detector's score for it, read by the
estimate's rule (``mask.min_confidence``, ``mask.uncertain``). No detection agreed on: 'mask_not_detected'.

The estimate still says which object is meant (a pair whose estimate finds nothing is rejected as before); the
detection gives its pixels. Like the estimate it masks the placed object only (pick two's first object stays
visible). Not measured on real frames: no published file could be run here (DATASHEET.md "Known deviations").
"""

from __future__ import annotations

import numpy as np

from alfredfc.alfred.rle import mask_box
from alfredfc.dataset.items import TypeMasks
from alfredfc.errors import EpisodeError
from alfredfc.stages.mask_inputs import MaskInputs


def detected_mask(inputs: MaskInputs, estimate: np.ndarray, found: TypeMasks) -> tuple[np.ndarray, float]:
    """The mask of the detection the receptacle box and the estimate agree on, and its score."""
    if found.masks.shape[1:] != estimate.shape:
        raise ValueError(f"{inputs.source}: detected masks {found.masks.shape[1:]}, frame {estimate.shape}")
    x1, y1, x2, y2 = mask_box(inputs.receptacle_mask)
    boxes = found.boxes.reshape(-1, 4)
    on_receptacle = (np.minimum(boxes[:, 2], x2) > np.maximum(boxes[:, 0], x1)) & (
        np.minimum(boxes[:, 3], y2) > np.maximum(boxes[:, 1], y1)
    )
    overlap = (found.masks & estimate).sum(axis=(1, 2))
    union = (found.masks | estimate).sum(axis=(1, 2))
    iou = overlap / np.maximum(union, 1)
    agreed = np.flatnonzero(on_receptacle & (overlap > 0))
    if not len(agreed):
        raise EpisodeError(
            "mask_not_detected",
            f"{inputs.source}: none of the {len(boxes)} detections of the placed object's type meets the "
            "receptacle's box and the estimated mask",
        )
    best = agreed[np.lexsort((-found.scores[agreed], -iou[agreed]))[0]]
    return found.masks[best], float(found.scores[best])
