"""Region sources: what gives the detect stage the regions of a frame, behind one interface, picked by the build
recipe's ``regions.source`` through ``REGION_SOURCES``. No torch here: a source's module is imported only when a
build loads it, so the recipe, the commands and ``alfredfc --help`` never pay for one.

The contract of a source (``alfredfc.detector.model.RegionDetector``, torchvision's Faster R-CNN, is the reference;
the stages call nothing else):

- its loader, ``load(config: DetectorConfig, scans, cache_dir) -> RegionSource`` (``alfredfc.recipe.detector``),
  builds it from the build recipe's ``[detector]``: the weights and classes files (never downloading),
  ``min_size``/``max_size``, ``score_threshold``, ``nms_threshold``, ``max_regions``, ``rpn_post_nms_top_n``,
  ``batch_size``, ``device``, ``amp``, ``backend``; ``scans`` are the episodes being built (``EpisodeScan``: a
  backend that calibrates draws its frames from them, never from a shipped file) and ``cache_dir`` (under
  ``OUT/.work``) is where it may keep what it derives from the weights, keyed by their hash; a setting it cannot
  honour is a ``RecipeError``, unusable weights a ``DetectorWeightsError``, each naming the key or the file;
- ``class_names``: the name of each class index (``classes`` values index it; the oracle maps ALFRED types onto it);
- ``detect(frames)``: for each RGB uint8 HxWx3 frame, its ``FrameRegions``: at most ``max_regions``, in descending
  score, boxes in frame pixels, the 1024-d feature (``FEATURE_DIM``: ReLU(fc6) of the box head) and
  ``box_geometry``;
- ``regions_for_boxes(frames, boxes, classes)``: ``FrameRegions`` at given frame boxes, in the given order (score 1,
  the given classes, features from the same head): the oracle's regions;
- ``has_mask_head`` and ``type_masks(frame, object_type)``: whether the weights are a Mask R-CNN's, and then the
  ``TypeMasks`` of a frame's detections of one type (class names as ``class_names``), for ``mask.source =
  "detector"``;
- ``describe()``: the JSON object the manifest records as ``detector``; it names the backend, the weights (sha256)
  and every setting that changes a region, so two builds that describe their source alike have the same regions;
- results never depend on batching, threads or the order of calls: the same frames give the same arrays (a build
  is resumable and byte-identical to an uninterrupted one).

A new backend (another runtime for the same detector, or another library's detector) is one module with its loader
and one entry below; the stages, the recipe and the commands take it from here.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from alfredfc.dataset.items import FrameRegions, TypeMasks


@runtime_checkable
class RegionSource(Protocol):
    """What the detect stage asks of a loaded region source (the module docstring's contract)."""

    class_names: Sequence[str]
    has_mask_head: bool

    def type_masks(self, frame: np.ndarray, object_type: str) -> TypeMasks: ...

    def detect(self, frames: Sequence[np.ndarray]) -> list[FrameRegions]: ...

    def regions_for_boxes(
        self, frames: Sequence[np.ndarray], boxes: Sequence[np.ndarray], classes: Sequence[np.ndarray]
    ) -> list[FrameRegions]: ...

    def describe(self) -> dict[str, object]: ...


@dataclass(frozen=True)
class SourceEntry:
    """One ``regions.source`` value: the loader to import (``module:function``) and where the boxes come from."""

    loader: str
    oracle: bool = False  # boxes of every object of the replay instance masks (regions_for_boxes), not detect()

    def load(self, config, scans: Sequence, cache_dir: Path) -> RegionSource:
        """The loaded source for the recipe's ``[detector]`` section and the build's episodes (importing its module
        now)."""
        module, function = self.loader.split(":")
        return getattr(importlib.import_module(module), function)(config, scans, cache_dir)


REGION_SOURCES: Mapping[str, SourceEntry] = {
    # torchvision's Faster R-CNN; detector.backend says what runs its backbone + FPN (torch, or OpenVINO on the CPU)
    "fasterrcnn_resnet50_fpn": SourceEntry("alfredfc.detector.model:load_region_source"),
    # the oracle's boxes with the features of that detector's box head at them
    "oracle": SourceEntry("alfredfc.detector.model:load_region_source", oracle=True),
}
