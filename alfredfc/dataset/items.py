"""The items read from a dataset, numpy only: a frame's regions as a region source gives them (``FrameRegions``, the
rows of ``regions/``; ``TypeMasks``, a Mask R-CNN's masks of one type), and a sample as a model reads it
(``FetchCarryItem`` of ``RegionArrays``), which a build (``alfredfc.dataset.loader``) and an export
(``alfredfc.export.reader``) both give, and which the export writes."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from alfredfc.boxes import GEOMETRY_DIM, box_geometry
from alfredfc.dataset.format import FEATURE_DIM, load_region_array
from alfredfc.errors import DatasetError


@dataclass(frozen=True)
class FrameRegions:
    """Regions of one frame, in descending score order; boxes are frame pixels (x1, y1, x2, y2), x2/y2 exclusive."""

    boxes: np.ndarray  # float32 [n, 4]
    scores: np.ndarray  # float32 [n]
    classes: np.ndarray  # int64 [n]
    features: np.ndarray  # float32 [n, 1024], ReLU(fc6)
    geometry: np.ndarray  # float32 [n, 7], see box_geometry


def frame_regions(frame_shape: tuple, boxes, scores, classes, features) -> FrameRegions:
    """The ``FrameRegions`` of a frame of ``frame_shape`` (H, W, ...), its geometry from its boxes."""
    height, width = frame_shape[:2]
    boxes = np.asarray(boxes, dtype=np.float32).reshape(-1, 4)
    return FrameRegions(
        boxes=boxes,
        scores=np.asarray(scores, dtype=np.float32),
        classes=np.asarray(classes, dtype=np.int64),
        features=np.asarray(features, dtype=np.float32).reshape(-1, FEATURE_DIM),
        geometry=box_geometry(boxes, width, height),
    )


@dataclass(frozen=True, eq=False)
class TypeMasks:
    """A Mask R-CNN's detections of one type in a frame, in descending score (``RegionDetector.type_masks``)."""

    boxes: np.ndarray  # float32 [n, 4], frame pixels
    scores: np.ndarray  # float32 [n]
    masks: np.ndarray  # bool [n, H, W]: the mask head's probability above 0.5 (torchvision's threshold)


@dataclass(frozen=True)
class RegionArrays:
    """Numpy regions ``[n, ...]`` with a validity mask (False on padding)."""

    features: np.ndarray
    geometry: np.ndarray
    mask: np.ndarray


@dataclass(frozen=True)
class FetchCarryItem:
    sample_id: str
    instruction: str
    target: RegionArrays  # n = 1
    destination: RegionArrays  # n = 1
    target_context: RegionArrays  # n = K
    destination_context: RegionArrays  # n = K
    y_targ: int
    y_dest: int
    y: int


def load_region_arrays(root: Path) -> dict[str, np.ndarray]:
    """The ``features`` and ``geometry`` arrays, memory-mapped: what a model reads of a region."""
    arrays = {name: load_region_array(root, name) for name in ("features", "geometry")}
    features, geometry = arrays["features"], arrays["geometry"]
    if features.ndim != 2 or geometry.shape != (features.shape[0], GEOMETRY_DIM):
        raise DatasetError(
            f"{Path(root) / 'regions'}: features {features.shape} and geometry {geometry.shape} "
            f"are not [R, D] and [R, {GEOMETRY_DIM}]"
        )
    return arrays


def region_arrays(arrays: dict[str, np.ndarray], rows: np.ndarray, pad_to: int) -> RegionArrays:
    """Rows of the ``features``/``geometry`` arrays as float32, zero-padded to ``pad_to`` (mask False there)."""
    features = np.zeros((pad_to, arrays["features"].shape[1]), np.float32)
    geometry = np.zeros((pad_to, GEOMETRY_DIM), np.float32)
    mask = np.zeros(pad_to, bool)
    features[: len(rows)] = arrays["features"][rows]
    geometry[: len(rows)] = arrays["geometry"][rows]
    mask[: len(rows)] = True
    return RegionArrays(features, geometry, mask)


def frame_context(arrays: dict[str, np.ndarray], frame_range, context_regions: int) -> RegionArrays:
    """The first ``context_regions`` regions (highest score first) of a frame's ``[start, stop)`` rows, padded."""
    start, stop = frame_range
    return region_arrays(arrays, np.arange(start, min(stop, start + context_regions)), context_regions)
