"""The label stage: a region is a positive, a negative or unused by its IoU with the frame's ground-truth box
(``alfredfc.boxes.box_iou``)."""

from __future__ import annotations

import numpy as np

POSITIVE = 1
NEGATIVE = 0
UNUSED = -1  # IoU strictly between the thresholds: neither a clear hit nor a clear miss, never sampled


def region_labels(ious: np.ndarray, positive: float = 0.7, negative: float = 0.3) -> np.ndarray:
    """1 where IoU >= ``positive``, 0 where IoU <= ``negative``, -1 (unused) in between; int8 like ``ious``."""
    if not negative < positive:
        raise ValueError(f"negative threshold {negative} must be below positive threshold {positive}")
    ious = np.asarray(ious, dtype=np.float64)
    labels = np.full(ious.shape, UNUSED, dtype=np.int8)
    labels[ious >= positive] = POSITIVE
    labels[ious <= negative] = NEGATIVE
    return labels
