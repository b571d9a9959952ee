"""Region features for checks (``regions.features``): the region source's fc6 (the paper's, kept as detected), or
ours, to prove what the trainer can learn: ``type-embedding``, a fixed seeded random vector per ALFRED type (an
oracle region knows its type, a detected one takes its class name) plus Gaussian noise of ``feature_noise`` times
the embedding's scale, features that carry the answer; ``zeros``, features that carry nothing (the blind control).
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence

import numpy as np

from alfredfc.dataset.format import FEATURE_DIM
from alfredfc.dataset.items import FrameRegions, frame_regions
from alfredfc.recipe.build import RegionsConfig

EMBEDDING_SCALE = 1.0  # the standard deviation of each entry of a type's vector


def _seed(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


def type_vector(type_name: str) -> np.ndarray:
    """The fixed vector of an ALFRED type (the same in every build: seeded by the name alone)."""
    rng = np.random.default_rng(_seed(f"alfredfc type-embedding {type_name}"))
    return (EMBEDDING_SCALE * rng.standard_normal(FEATURE_DIM)).astype(np.float32)


def region_features(regions: FrameRegions, types: Sequence[str], config: RegionsConfig, key: str) -> FrameRegions:
    """``regions`` with the features ``config.features`` asks for; ``types`` names each region's type and ``key``
    (the episode and frame) seeds the noise, so a rebuild or a resumed build gives the same arrays."""
    if config.features == "fc6":
        return regions
    features = np.zeros((len(types), FEATURE_DIM), np.float32)
    if config.features == "type-embedding" and len(types):
        noise = np.random.default_rng(_seed(f"alfredfc feature noise {key}")).standard_normal(features.shape)
        features = np.stack([type_vector(name) for name in types])
        features = (features + config.feature_noise * EMBEDDING_SCALE * noise).astype(np.float32)
    return dataclasses.replace(regions, features=features)


def oracle_regions(frame: np.ndarray, boxes: np.ndarray, classes: np.ndarray) -> FrameRegions:
    """The oracle's regions of ``frame`` as ``regions_for_boxes`` gives them (score 1), their features left to
    ``region_features``: a build whose features are not fc6 never runs the box head."""
    n = len(boxes)
    return frame_regions(frame.shape, boxes, np.ones(n, np.float32), classes, np.zeros((n, FEATURE_DIM), np.float32))
