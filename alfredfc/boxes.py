"""Box geometry, the one place for it: IoU and the paper's 7-d position encoding.

Convention: boxes are ``(x1, y1, x2, y2)`` with ``x2``/``y2`` exclusive (see ``alfredfc.alfred.records``), so
area = ``(x2 - x1) * (y2 - y1)`` and the intersection of two boxes is
``max(0, min(x2) - max(x1)) * max(0, min(y2) - max(y1))``; no +1 anywhere. A box of zero area has IoU 0 with
everything, itself included.
"""

from __future__ import annotations

import numpy as np

GEOMETRY_DIM = 7


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box of ``a`` [n, 4] with every box of ``b`` [m, 4], as float64 [n, m]."""
    a = _as_boxes(a, "a")
    b = _as_boxes(b, "b")
    area_a, area_b = box_areas(a), box_areas(b)
    width = (np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])).clip(min=0)
    height = (np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])).clip(min=0)
    intersection = width * height
    union = area_a[:, None] + area_b[None, :] - intersection
    iou = np.zeros_like(union)
    np.divide(intersection, union, out=iou, where=union > 0)
    return iou


def box_areas(boxes: np.ndarray) -> np.ndarray:
    """The area of every box [n, 4] (zero for an empty one), as float64 [n]."""
    boxes = _as_boxes(boxes, "boxes")
    return (boxes[:, 2] - boxes[:, 0]).clip(min=0) * (boxes[:, 3] - boxes[:, 1]).clip(min=0)


def box_geometry(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """The paper's 7-d position encoding [x1/W, y1/H, x2/W, y2/H, w/W, h/H, wh/(WH)] per box."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    x1, y1, x2, y2 = boxes.T
    w, h = x2 - x1, y2 - y1
    geometry = np.stack(
        [x1 / width, y1 / height, x2 / width, y2 / height, w / width, h / height, w * h / (width * height)], axis=1
    )
    return geometry.astype(np.float32)


def _as_boxes(boxes: np.ndarray, name: str) -> np.ndarray:
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.ndim == 1 and boxes.shape[0] == 4:
        boxes = boxes[None, :]
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise ValueError(f"box_iou: {name} must have shape [n, 4], got {boxes.shape}")
    return boxes
