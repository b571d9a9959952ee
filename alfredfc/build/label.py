"""Label detected regions against a frame's ground-truth box.

IoU convention: boxes are ``(x1, y1, x2, y2)`` with ``x2``/``y2`` exclusive (see ``alfredfc.alfred.records``), so
area = ``(x2 - x1) * (y2 - y1)`` and the intersection of two boxes is
``max(0, min(x2) - max(x1)) * max(0, min(y2) - max(y1))``; no +1 anywhere. A box of zero area has IoU 0 with
everything, itself included.
"""

from __future__ import annotations

import numpy as np

POSITIVE = 1
NEGATIVE = 0
UNUSED = -1  # IoU strictly between the thresholds: neither a clear hit nor a clear miss, never sampled


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box of ``a`` [n, 4] with every box of ``b`` [m, 4], as float64 [n, m]."""
    a = _as_boxes(a, "a")
    b = _as_boxes(b, "b")
    area_a = (a[:, 2] - a[:, 0]).clip(min=0) * (a[:, 3] - a[:, 1]).clip(min=0)
    area_b = (b[:, 2] - b[:, 0]).clip(min=0) * (b[:, 3] - b[:, 1]).clip(min=0)
    width = (np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])).clip(min=0)
    height = (np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])).clip(min=0)
    intersection = width * height
    union = area_a[:, None] + area_b[None, :] - intersection
    iou = np.zeros_like(union)
    np.divide(intersection, union, out=iou, where=union > 0)
    return iou


def region_labels(ious: np.ndarray, positive: float = 0.7, negative: float = 0.3) -> np.ndarray:
    """1 where IoU >= ``positive``, 0 where IoU <= ``negative``, -1 (unused) in between; int8 like ``ious``."""
    if not negative < positive:
        raise ValueError(f"negative threshold {negative} must be below positive threshold {positive}")
    ious = np.asarray(ious, dtype=np.float64)
    labels = np.full(ious.shape, UNUSED, dtype=np.int8)
    labels[ious >= positive] = POSITIVE
    labels[ious <= negative] = NEGATIVE
    return labels


def _as_boxes(boxes: np.ndarray, name: str) -> np.ndarray:
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.ndim == 1 and boxes.shape[0] == 4:
        boxes = boxes[None, :]
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise ValueError(f"box_iou: {name} must have shape [n, 4], got {boxes.shape}")
    return boxes
