"""Where the detector's weights and class names come from: a state-dict file, torchvision's COCO file in the
local torch hub cache, a published file ``alfredfc weights download`` put there, or a seeded random
initialisation. Nothing here ever downloads (``alfredfc weights download`` does, on request:
``alfredfc.detector.download``).

A file's layout is read from its state dict (``WeightsLayout``): the class count from the box predictor, the anchors
from the RPN head's ``cls_logits`` (3 per location: torchvision's; 32: ALFWorld's and FILM's, ``ANCHOR_LAYOUTS``),
a Mask R-CNN's mask head (loaded with the rest; regions need the boxes and fc6 only, ``mask.source = "detector"``
uses it), and frozen BatchNorm (no
``num_batches_tracked``: torchvision <= 0.8's ``FrozenBatchNorm2d``, eps 0, which every published ALFRED detector and
torchvision's COCO v1 file were trained with). Anything else is refused, saying what was found.

The class names (a preset or a class-names file, its format) are ``alfredfc.recipe.classes``'.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from torchvision.models.detection import FasterRCNN_ResNet50_FPN_Weights

from alfredfc.checkpoint import read_state_dict
from alfredfc.dataset.io import sha256_file
from alfredfc.errors import DetectorWeightsError
from alfredfc.recipe.classes import class_names
from alfredfc.recipe.published import PUBLISHED_FILES

CLASS_SCORE_KEY = "roi_heads.box_predictor.cls_score.weight"  # [num_classes, 1024] in every FasterRCNN state dict
RPN_LOGITS_KEY = "rpn.head.cls_logits.weight"  # [anchors per location, 256, 1, 1]
MASK_HEAD_PREFIXES = ("roi_heads.mask_head.", "roi_heads.mask_predictor.")  # a Mask R-CNN's (mask.source)
COCO_WEIGHTS = FasterRCNN_ResNet50_FPN_Weights.COCO_V1


@dataclass(frozen=True)
class AnchorLayout:
    """An RPN's anchors: sizes and aspect ratios per FPN level (torchvision's ``AnchorGenerator`` arguments)."""

    sizes: tuple[tuple[int, ...], ...]
    aspect_ratios: tuple[tuple[float, ...], ...]

    def per_location(self) -> int:
        return len(self.sizes[0]) * len(self.aspect_ratios[0])


ANCHOR_LAYOUTS = {
    # torchvision's FasterRCNN default (the COCO file, MOCA, E.T.)
    "torchvision": AnchorLayout(((32,), (64,), (128,), (256,), (512,)), ((0.5, 1.0, 2.0),) * 5),
    # alfworld/agents/detector/mrcnn.py get_model_instance_segmentation (ALFWorld, FILM): RPNHead(256, 32)
    "alfworld": AnchorLayout(((4, 8, 16, 32, 64, 128, 256, 512),) * 5, ((0.25, 0.5, 1.0, 2.0),) * 5),
}


@dataclass(frozen=True)
class WeightsLayout:
    """What a state dict is, read from its tensors (module docstring)."""

    anchors: str  # an ANCHOR_LAYOUTS key
    num_classes: int
    mask_head: bool  # a Mask R-CNN file: the model is built with its mask head
    frozen_batch_norm: bool  # no num_batches_tracked: FrozenBatchNorm2d, eps 0

    def describe(self) -> dict[str, object]:
        return {
            "model": "Mask R-CNN" if self.mask_head else "Faster R-CNN",
            "anchors": self.anchors,
            "anchors_per_location": ANCHOR_LAYOUTS[self.anchors].per_location(),
            "num_classes": self.num_classes,
            "frozen_batch_norm": self.frozen_batch_norm,
        }


DEFAULT_LAYOUT = WeightsLayout("torchvision", 0, False, False)  # random init: torchvision's own model


@dataclass(frozen=True)
class DetectorWeights:
    """Resolved weights: ``state_dict`` is None for a random initialisation."""

    state_dict: Mapping[str, torch.Tensor] | None
    class_names: tuple[str, ...]
    source: str  # "file", "torch-hub-coco-v1", "torch-hub-<published name>" or "random-init"
    path: Path | None
    sha256: str | None
    batch_norm_eps: float  # 0.0 for frozen BatchNorm (torchvision's COCO v1 and the published files); else 1e-5
    layout: WeightsLayout = DEFAULT_LAYOUT
    classes_preset: str | None = None  # the CLASS_PRESETS name the class names came from


def coco_hub_path() -> Path:
    """Where torchvision keeps its COCO v1 Faster R-CNN file once downloaded (we only ever look there)."""
    return hub_checkpoint(os.path.basename(COCO_WEIGHTS.url))


def hub_checkpoint(name: str) -> Path:
    """A file in the torch hub cache's checkpoints folder, where ``weights download`` puts what it fetches."""
    return Path(torch.hub.get_dir()) / "checkpoints" / name


def coco_class_names() -> tuple[str, ...]:
    return tuple(COCO_WEIGHTS.meta["categories"])


def resolve_weights(weights: Path | None, classes: Path | None, random_init: bool) -> DetectorWeights:
    """Pick the weights source: an explicit file, else the hub-cached published file of a preset with a download,
    else the hub-cached COCO file, else random init if asked."""
    if random_init:
        if weights is not None:
            raise DetectorWeightsError(f"{weights}: a weights file and random initialisation exclude each other")
        names, preset = class_names(classes, None) if classes is not None else (coco_class_names(), None)
        return DetectorWeights(None, names, "random-init", None, None, 1e-5, classes_preset=preset)
    source = "file"
    published = next((n for n, f in PUBLISHED_FILES.items() if f.classes == str(classes)), None)
    if weights is None and published is not None:
        weights, source = hub_checkpoint(PUBLISHED_FILES[published].file), f"torch-hub-{published}"
        if not weights.is_file():
            raise DetectorWeightsError(
                f"{weights}: not there; run `alfredfc weights download {published}` (the file "
                f"detector.classes = {str(classes)!r} names), or pass --detector-weights FILE"
            )
    if weights is not None:
        weights = Path(weights)
        if not weights.is_file():
            raise DetectorWeightsError(f"{weights}: detector weights file not found")
        names, preset = class_names(classes, weights)
        return file_weights(weights, names, source, preset)
    hub_file = coco_hub_path()
    if hub_file.is_file():  # torchvision's own rule for this file: BatchNorm eps 0 (overwrite_eps)
        return file_weights(hub_file, coco_class_names(), "torch-hub-coco-v1", None, batch_norm_eps=0.0)
    raise DetectorWeightsError(
        f"no detector weights: run `alfredfc weights download` (fetches torchvision's COCO Faster R-CNN file, "
        f"checked, into the torch hub cache), or put that file ({COCO_WEIGHTS.url}) at {hub_file} yourself, "
        "or pass --detector-weights FILE (a torchvision Faster or Mask R-CNN state dict: MOCA's, E.T.'s, "
        "ALFWorld's, FILM's or your own) with --detector-classes FILE or PRESET, "
        "or --random-init-detector for tests and demos"
    )


def file_weights(
    path: Path, names: tuple[str, ...], source: str, preset: str | None, batch_norm_eps: float | None = None
) -> DetectorWeights:
    """A weights file read, its layout recognised and checked against the class names.
    ``batch_norm_eps`` None: 0 for frozen BatchNorm, 1e-5 otherwise (the module docstring)."""
    state = read_state_dict(path, DetectorWeightsError)
    layout = recognise_layout(state, path)
    if layout.num_classes != len(names):
        raise DetectorWeightsError(
            f"{path}: the weights have {layout.num_classes} classes but the class names list {len(names)}"
            + (f" (preset {preset!r})" if preset else "")
        )
    eps = batch_norm_eps if batch_norm_eps is not None else 0.0 if layout.frozen_batch_norm else 1e-5
    return DetectorWeights(state, names, source, path, sha256_file(path), eps, layout, preset)


def recognise_layout(state: Mapping[str, torch.Tensor], path: Path) -> WeightsLayout:
    """The ``WeightsLayout`` of a state dict; a ``DetectorWeightsError`` saying what was found otherwise."""
    for key, what in ((CLASS_SCORE_KEY, "box predictor"), (RPN_LOGITS_KEY, "RPN head")):
        if key not in state:
            sample = ", ".join(list(state)[:3]) or "no keys"
            raise DetectorWeightsError(
                f"{path}: not a torchvision Faster/Mask R-CNN state dict: no {what} ({key}); found {len(state)} "
                f"keys ({sample}, ...)"
            )
    per_location = state[RPN_LOGITS_KEY].shape[0]
    anchors = next((name for name, a in ANCHOR_LAYOUTS.items() if a.per_location() == per_location), None)
    if anchors is None:
        known = ", ".join(f"{a.per_location()} ({name})" for name, a in ANCHOR_LAYOUTS.items())
        raise DetectorWeightsError(
            f"{path}: the RPN head has {per_location} anchors per location ({RPN_LOGITS_KEY} "
            f"{list(state[RPN_LOGITS_KEY].shape)}); alfredfc knows the anchor layouts of {known}"
        )
    return WeightsLayout(
        anchors=anchors,
        num_classes=state[CLASS_SCORE_KEY].shape[0],
        mask_head=any(key.startswith(MASK_HEAD_PREFIXES) for key in state),
        frozen_batch_norm=not any(key.endswith(".num_batches_tracked") for key in state),
    )
