"""The detect stage: torchvision's Faster R-CNN (ResNet-50 FPN, v1) regions with their ReLU(fc6) features.

``RegionDetector`` is the reference region source (the contract of ``alfredfc.region_sources``) and
``load_region_source`` the loader of the registry's torchvision entries (``fasterrcnn_resnet50_fpn``, ``oracle``).

One backbone pass per image: transform -> backbone -> RPN -> ROI heads give the detections, then the final boxes
(in the resized image's coordinates) are pooled from the same FPN maps through ``box_roi_pool`` and the box head's
fc6 + ReLU, the 1024-d vector the paper feeds to SHeFU. Boxes come back in frame coordinates.

Speed is set by the config, on purpose and recorded by ``describe()``: ``min_size``/``max_size`` (torchvision
resizes every frame; 800 is its default, 300 is the ALFRED frame's own size), ``rpn_post_nms_top_n`` (proposals
through the box head, 1000 by default), ``batch_size``. Thread counts are the caller's: this module never calls
``torch.set_num_threads`` (the CLI does, from its flag); ``describe()`` records the count in effect. The backbone
runs as an inference copy: each eval-mode BatchNorm folded into the convolution before it (one pass over the
activations fewer per layer) and in channels_last memory format (oneDNN's fast convolution layout); its results
equal the loaded model's to float rounding. ``RegionDetector.model`` stays the torchvision model as loaded, so its
state dict is the weights file's.

``amp`` (off by default so features match float32 runs to rounding) runs the backbone + FPN, most of the FLOPs,
under autocast, float16 on CUDA and bfloat16 on the CPU, and hands float32 maps on. On a CPU with AVX512-BF16 or AMX
bfloat16 convolutions run faster than float32 (docs/results.md, "Detect stage"); elsewhere oneDNN emulates them,
slower than float32. The RPN, ROI heads and fc6 pooling stay float32:
torchvision's BoxCoder decodes in the deltas' dtype, and float16 coordinates are only 0.5-1 px exact at 800-1333 px
(bfloat16: 4-8 px), so autocasting them would move boxes.

``backend`` (torch by default) hands the ``DetectorTrunk`` (backbone + FPN and the RPN head's convolutions) to a CPU
runtime (``RUNTIMES``: OpenVINO, ONNX Runtime; ``detector/openvino.py``, ``detector/onnxruntime.py``) in its
precision (f32, bf16, int8); the proposals then take torchvision's own steps after the head, and the box head runs in
bfloat16 where the runtime's float layers do. The choice and its measured speed and agreement: docs/detector.md.
"""

from __future__ import annotations

import copy
import threading
from collections import OrderedDict
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import fields
from pathlib import Path

import numpy as np
import torch
import torchvision
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_weights
from torchvision.models.detection import MaskRCNN, fasterrcnn_resnet50_fpn, maskrcnn_resnet50_fpn
from torchvision.models.detection.backbone_utils import resnet_fpn_backbone
from torchvision.models.detection.faster_rcnn import FasterRCNN
from torchvision.models.detection.rpn import AnchorGenerator, RPNHead, concat_box_prediction_layers
from torchvision.models.detection.transform import resize_boxes
from torchvision.ops.misc import FrozenBatchNorm2d

from alfredfc.dataset.items import FrameRegions, TypeMasks, frame_regions
from alfredfc.detector.onnxruntime import OnnxRuntimeTrunk
from alfredfc.detector.openvino import OpenVinoTrunk
from alfredfc.detector.runtime import (
    CalibrationFrames,
    DetectorTrunk,
    cache_key,
    calibration_frames,
    package_versions,
)
from alfredfc.detector.weights import ANCHOR_LAYOUTS, DetectorWeights, resolve_weights
from alfredfc.errors import DetectorWeightsError, RecipeError
from alfredfc.recipe.detector import AMP_PRECISIONS, BACKBONES, DetectorConfig

AMP_DTYPES = {device: getattr(torch, name) for device, name in AMP_PRECISIONS.items()}  # as torch dtypes
RUNTIMES = {"onnxruntime": OnnxRuntimeTrunk, "openvino": OpenVinoTrunk}  # what runs a detector.backend's trunk
MASK_THRESHOLD = 0.5  # a mask head's pixel probability that counts as the object (torchvision's evaluation's)


class RegionDetector:
    """A loaded detector; build it with ``load_detector``."""

    def __init__(
        self,
        model: FasterRCNN,
        config: DetectorConfig,
        weights: DetectorWeights,
        device: torch.device,
        calibration: CalibrationFrames | None = None,
        cache_dir: Path | None = None,
    ):
        self.model = model
        self.config = config
        self.device = device
        self.class_names = weights.class_names
        self._weights = weights
        self._calibration = calibration
        self._mask_lock = threading.Lock()  # type_masks: the extract threads share the model, one frame at a time
        self._backbone_net = inference_backbone(model.backbone)
        # a runtime's trunk, and the names of the FPN maps among its outputs (torch: None, [])
        self._runtime, self._map_names = (
            (None, []) if config.backend == "torch" else self._runtime_trunk(calibration, cache_dir)
        )
        # the box head in the runtime's float precision: bfloat16 where the trunk's float layers are (AMX's matrix
        # products), so that it does not become the stage's cost once the trunk is fast
        self._bf16_box_head = self._runtime is not None and self._runtime.float_precision() == "bf16"

    def detect(self, images: Sequence[np.ndarray]) -> list[FrameRegions]:
        """Detected regions of each RGB uint8 HxWx3 frame, batched by ``config.batch_size``."""
        frames = _check_frames(images)
        results: list[FrameRegions] = []
        for batch in _same_shape_batches(frames, self.config.batch_size):
            results.extend(self._detect_batch(batch))
        return results

    @property
    def has_mask_head(self) -> bool:
        return isinstance(self.model, MaskRCNN)

    def type_masks(self, frame: np.ndarray, object_type: str) -> TypeMasks:
        """The detections of ``object_type`` (by ``class_names``) in one RGB frame with their masks: torchvision's own
        MaskRCNN forward of the loaded model (float32, whatever ``backend`` and ``amp`` say; regions do not use it)."""
        if not self.has_mask_head:
            raise RecipeError(f"{self._weights.path or self._weights.source}: no mask head (not a Mask R-CNN file)")
        (frame,) = _check_frames([frame])
        labels = torch.tensor([i for i, name in enumerate(self.class_names) if name == object_type], dtype=torch.int64)
        with self._mask_lock, torch.inference_mode():
            image = torch.from_numpy(frame).to(self.device).permute(2, 0, 1).float().div_(255.0)
            found = self.model([image])[0]
            keep = torch.isin(found["labels"], labels.to(self.device))
            return TypeMasks(
                boxes=found["boxes"][keep].cpu().numpy().astype(np.float32).reshape(-1, 4),
                scores=found["scores"][keep].cpu().numpy().astype(np.float32),
                masks=(found["masks"][keep, 0] > MASK_THRESHOLD).cpu().numpy(),
            )

    def regions_for_boxes(
        self,
        images: Sequence[np.ndarray],
        boxes_per_image: Sequence[np.ndarray],
        classes_per_image: Sequence[np.ndarray],
    ) -> list[FrameRegions]:
        """Regions at given frame boxes (the oracle detector): score 1.0, features from the same head."""
        frames = _check_frames(images)
        if not len(frames) == len(boxes_per_image) == len(classes_per_image):
            raise ValueError(
                f"{len(frames)} images, {len(boxes_per_image)} box arrays and {len(classes_per_image)} class arrays"
            )
        boxes = [_check_boxes(b, f.shape, i) for i, (b, f) in enumerate(zip(boxes_per_image, frames))]
        classes = [np.asarray(c, dtype=np.int64).reshape(-1) for c in classes_per_image]
        for i, (b, c) in enumerate(zip(boxes, classes)):
            if len(b) != len(c):
                raise ValueError(f"image {i}: {len(b)} boxes but {len(c)} classes")
        results: list[FrameRegions] = []
        start = 0
        for batch in _same_shape_batches(frames, self.config.batch_size):
            stop = start + len(batch)
            with torch.inference_mode():
                image_list, features, _ = self._trunk(batch)
                features = _contiguous(features)
                frame_boxes = [torch.from_numpy(b).to(self.device) for b in boxes[start:stop]]
                resized = [
                    resize_boxes(b, list(f.shape[:2]), list(size))
                    for b, f, size in zip(frame_boxes, batch, image_list.image_sizes)
                ]
                pooled = self._fc6(features, resized, image_list.image_sizes)
            for frame, b, c, feats in zip(batch, boxes[start:stop], classes[start:stop], pooled):
                results.append(frame_regions(frame.shape, b, np.ones(len(b), np.float32), c, feats.cpu().numpy()))
            start = stop
        return results

    def describe(self) -> dict[str, object]:
        """What the manifest records about the detector."""
        weights = self._weights
        return {
            "model": f"torchvision {type(self.model).__name__}, {self.config.backbone} FPN (v1, TwoMLPHead)",
            "backbone": self.config.backbone,
            "feature": "relu(fc6)",
            "torchvision_version": torchvision.__version__,
            "weights_source": weights.source,
            "weights_path": str(weights.path) if weights.path is not None else None,
            "weights_sha256": weights.sha256,
            "seed": self.config.seed if weights.source == "random-init" else None,
            "num_classes": len(self.class_names),
            "classes_preset": weights.classes_preset,
            "classes_path": str(self.config.classes) if self.config.classes and not weights.classes_preset else None,
            "layout": weights.layout.describe() if weights.state_dict is not None else None,
            "batch_norm_eps": weights.batch_norm_eps,
            **{f.name: getattr(self.config, f.name) for f in fields(self.config) if "fasterrcnn" in f.metadata},
            "batch_size": self.config.batch_size,
            "device": str(self.device),
            "memory_format": "channels_last",
            "batch_norm": "folded into the convolutions",
            "amp": f"{AMP_PRECISIONS[self.device.type]} backbone+FPN" if self.config.amp else "off",
            **self._describe_backend(),
            "torch_threads": torch.get_num_threads(),
        }

    def _describe_backend(self) -> dict[str, object]:
        """The backend and precision of the trunk and box head (and for int8, its calibration)."""
        if self.config.backend == "torch":
            return {"backend": "torch"}
        return {
            "backend": self.config.backend,
            "backend_runs": "backbone + FPN + RPN head convolutions",
            "backend_precision": self.config.backend.split("-")[1],
            "backend_float_precision": self._runtime.float_precision(),
            "box_head_precision": "bf16" if self._bf16_box_head else "f32",
            "backend_versions": package_versions(type(self._runtime).PACKAGES),
            "calibration": self._calibration.description if self.config.backend.endswith("int8") else None,
        }

    def _runtime_trunk(self, calibration: CalibrationFrames | None, cache_dir: Path | None):
        """The trunk on the backend's runtime (int8 calibrated on the transformed calibration frames) and the names
        of its FPN maps."""
        runtime = RUNTIMES[self.config.backend.split("-")[0]]
        trunk = DetectorTrunk(self._backbone_net, self.model.rpn.head).eval()
        with torch.no_grad():
            sample = self._transform([np.zeros((300, 300, 3), np.uint8)]).tensors
            map_names = list(self._backbone_net(sample).keys())
        transformed = None
        if calibration is not None:

            def transformed():
                with torch.no_grad():
                    return [self._transform([frame]).tensors for frame in calibration.frames]

        cache = None
        if cache_dir is not None and self.config.backend.endswith("int8"):
            cache = cache_dir / cache_key(trunk, self.config.backend, calibration, sample.shape[-2:], runtime.PACKAGES)
        return runtime(trunk, self.config.backend, sample, transformed, cache, torch.get_num_threads()), map_names

    def _transform(self, frames: Sequence[np.ndarray]):
        tensors = [torch.from_numpy(f).to(self.device).permute(2, 0, 1).float().div_(255.0) for f in frames]
        image_list, _ = self.model.transform(tensors)
        return image_list

    def _trunk(self, frames: Sequence[np.ndarray]):
        """The resized batch, its FPN maps and, where a runtime ran the trunk, the RPN head's outputs (objectness,
        deltas per level; None when torch runs the RPN whole)."""
        image_list = self._transform(frames)
        batch = image_list.tensors.contiguous(memory_format=torch.channels_last)
        if self._runtime is not None:
            outputs = self._runtime(batch)
            levels = len(self._map_names)
            maps = OrderedDict(zip(self._map_names, outputs[:levels]))
            return image_list, maps, (outputs[levels : 2 * levels], outputs[2 * levels :])
        with torch.autocast(self.device.type, dtype=AMP_DTYPES.get(self.device.type), enabled=self.config.amp):
            features = self._backbone_net(batch)
        return image_list, {name: maps.float() for name, maps in features.items()}, None

    def _proposals(self, image_list, features, head) -> list[torch.Tensor]:
        """The RPN's proposals: torchvision's RPN whole, or its steps after the head (anchors, decoding, top-n, NMS:
        ``RegionProposalNetwork.forward``'s own lines) on a runtime's head outputs."""
        rpn = self.model.rpn
        if head is None:
            return rpn(image_list, features)[0]
        objectness, deltas = head
        anchors = rpn.anchor_generator(image_list, list(features.values()))
        per_level = [level[0].numel() for level in objectness]
        objectness, deltas = concat_box_prediction_layers(objectness, deltas)
        proposals = rpn.box_coder.decode(deltas, anchors).view(len(anchors), -1, 4)
        return rpn.filter_proposals(proposals, objectness, image_list.image_sizes, per_level)[0]

    def _box_head_precision(self):
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=self._bf16_box_head)

    def _fc6(self, features, boxes: list[torch.Tensor], image_sizes) -> tuple[torch.Tensor, ...]:
        """ReLU(fc6) of each box (resized-image coordinates), from FPN maps already computed."""
        pooled = self._roi_pool(features, boxes, image_sizes).flatten(start_dim=1)
        fc6 = self.model.roi_heads.box_head.fc6
        with self._box_head_precision():
            return tuple(F.relu(fc6(rows)).float() for rows in _per_frame(pooled, boxes))

    def _roi_pool(self, features, boxes: list[torch.Tensor], image_sizes) -> torch.Tensor:
        """``box_roi_pool`` with the images shared out over the torch threads, on CPU.

        torchvision's CPU roi_align runs on one thread whatever the thread count; each image's RoIs are pooled
        independently, so pooling image groups on parallel threads gives the same tensor, in less time.
        """
        pool = self.model.roi_heads.box_roi_pool
        workers = min(len(boxes), torch.get_num_threads())
        if self.device.type != "cpu" or workers < 2:
            return pool(features, boxes, image_sizes)
        bounds = np.linspace(0, len(boxes), workers + 1).round().astype(int)

        def pool_images(start: int, stop: int) -> torch.Tensor:
            with torch.inference_mode():
                maps = {name: tensor[start:stop] for name, tensor in features.items()}
                return pool(maps, boxes[start:stop], image_sizes[start:stop])

        with ThreadPoolExecutor(workers) as executor:
            return torch.cat(list(executor.map(pool_images, bounds[:-1], bounds[1:])))

    def _detect_batch(self, frames: Sequence[np.ndarray]) -> list[FrameRegions]:
        """torchvision's eval forward (trunk, RPN, then the ROI heads' steps) with the pooling above, then fc6
        pooling."""
        heads = self.model.roi_heads
        with torch.inference_mode():
            image_list, features, head = self._trunk(frames)
            proposals = self._proposals(image_list, features, head)
            features = _contiguous(features)
            sizes = image_list.image_sizes
            pooled = self._roi_pool(features, proposals, sizes)
            with self._box_head_precision():
                logits, deltas = (
                    torch.cat(parts).float()
                    for parts in zip(
                        *(heads.box_predictor(heads.box_head(rows)) for rows in _per_frame(pooled, proposals))
                    )
                )
            resized, scores, labels = heads.postprocess_detections(logits, deltas, proposals, sizes)
            vectors = self._fc6(features, resized, sizes)
            frame_boxes = [resize_boxes(b, list(size), list(f.shape[:2])) for b, size, f in zip(resized, sizes, frames)]
        results = []
        for frame, boxes, frame_scores, frame_labels, feats in zip(frames, frame_boxes, scores, labels, vectors):
            frame_scores = frame_scores.cpu().numpy()
            order = np.argsort(-frame_scores, kind="stable")[: self.config.max_regions]
            results.append(
                frame_regions(
                    frame.shape,
                    boxes.cpu().numpy()[order],
                    frame_scores[order],
                    frame_labels.cpu().numpy()[order],
                    feats.cpu().numpy()[order],
                )
            )
        return results


def detector_model(
    backbone: str, num_classes: int, anchors: str = "torchvision", masks: bool = False, **options
) -> FasterRCNN:
    """An untrained FasterRCNN v1 (with ``masks``, its MaskRCNN: torchvision's mask head) on ``backbone`` (see
    BACKBONES) with the RPN of the ``anchors`` layout (``ANCHOR_LAYOUTS``: the generator and an ``RPNHead`` with as
    many anchors per location); ``options`` are FasterRCNN's keyword arguments.

    Without pretrained weights torchvision uses trainable BatchNorm2d everywhere; the smaller backbones do the same,
    so one state-dict layout and one eps rule hold for all of them.
    """
    if anchors != "torchvision":
        layout = ANCHOR_LAYOUTS[anchors]
        options["rpn_anchor_generator"] = AnchorGenerator(sizes=layout.sizes, aspect_ratios=layout.aspect_ratios)
        options["rpn_head"] = RPNHead(256, layout.per_location())  # 256: the FPN's channels
    if backbone == "resnet50":
        build = maskrcnn_resnet50_fpn if masks else fasterrcnn_resnet50_fpn
        return build(weights=None, weights_backbone=None, num_classes=num_classes, **options)
    if backbone not in BACKBONES:
        raise ValueError(f"detector backbone must be one of {BACKBONES}, got {backbone!r}")
    features = resnet_fpn_backbone(
        backbone_name=backbone, weights=None, norm_layer=torch.nn.BatchNorm2d, trainable_layers=5
    )
    return (MaskRCNN if masks else FasterRCNN)(features, num_classes=num_classes, **options)


def load_detector(
    config: DetectorConfig, calibration: CalibrationFrames | None = None, cache_dir: Path | None = None
) -> RegionDetector:
    """Build the torchvision model with the config's sizes and thresholds and load its weights (never downloads).

    ``calibration`` and ``cache_dir`` serve the int8 backends: the frames it quantises with, and where
    the quantised model is kept (under the weights' hash).
    """
    device = torch.device(config.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise RecipeError(f"detector device {config.device!r} asked for, but torch sees no CUDA device")
    weights = resolve_weights(config.weights, config.classes, config.random_init)
    options = {**config.fasterrcnn_options(), "anchors": weights.layout.anchors, "masks": weights.layout.mask_head}
    if weights.state_dict is None:
        with torch.random.fork_rng(devices=[]):  # seeded without touching the caller's generator
            torch.manual_seed(config.seed)
            model = detector_model(config.backbone, len(weights.class_names), **options)
    else:
        model = detector_model(config.backbone, len(weights.class_names), **options)
        try:
            model.load_state_dict(weights.state_dict)
        except RuntimeError as error:
            found = ", ".join(f"{k} {v}" for k, v in weights.layout.describe().items())
            raise DetectorWeightsError(
                f"{weights.path}: does not fit a {config.backbone} FPN {weights.layout.describe()['model']} with the "
                "layout found "
                f"({found}; is detector.backbone right?): {error}"
            ) from error
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.eps = weights.batch_norm_eps
    model.eval().to(device)
    return RegionDetector(model, config, weights, device, calibration, cache_dir)


def load_region_source(config: DetectorConfig, scans: Sequence, cache_dir: Path) -> RegionDetector:
    """The registry's loader (``alfredfc.region_sources``): ``load_detector`` with, for an int8 backend, calibration
    frames drawn from ``scans`` (the episodes being built)."""
    calibration = calibration_frames(scans, config.calibration_frames) if config.backend.endswith("int8") else None
    return load_detector(config, calibration, cache_dir)


def inference_backbone(backbone: torch.nn.Module) -> torch.nn.Module:
    """A copy of an eval-mode backbone with every BatchNorm folded into its convolution, in channels_last.

    ResNet names each pair ``convN``/``bnN`` in one block and ``downsample = Sequential(conv, bn)``; those are the
    pairs folded. The copy costs the backbone's memory once more and saves a pass over every activation map.
    """
    folded = copy.deepcopy(backbone).eval()
    norms = (torch.nn.BatchNorm2d, FrozenBatchNorm2d)
    for module in list(folded.modules()):
        children = dict(module.named_children())
        pairs = [(name, "bn" + name[4:]) for name in children if name.startswith("conv")]
        if isinstance(module, torch.nn.Sequential) and len(children) == 2:
            pairs.append(("0", "1"))
        for conv_name, norm_name in pairs:
            conv, norm = children.get(conv_name), children.get(norm_name)
            if isinstance(conv, torch.nn.Conv2d) and isinstance(norm, norms):
                setattr(module, conv_name, _fold(conv, norm))
                setattr(module, norm_name, torch.nn.Identity())
    return folded.to(memory_format=torch.channels_last)


def _fold(conv: torch.nn.Conv2d, norm: torch.nn.Module) -> torch.nn.Conv2d:
    fused = copy.deepcopy(conv)
    fused.weight, fused.bias = fuse_conv_bn_weights(
        conv.weight, conv.bias, norm.running_mean, norm.running_var, norm.eps, norm.weight, norm.bias
    )
    return fused


def _check_frames(images: Sequence[np.ndarray]) -> list[np.ndarray]:
    frames = [np.ascontiguousarray(image) for image in images]
    for i, frame in enumerate(frames):
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"image {i}: expected an RGB uint8 HxWx3 array, got {frame.dtype} {frame.shape}")
    return frames


def _check_boxes(boxes: np.ndarray, shape: tuple[int, ...], index: int) -> np.ndarray:
    boxes = np.asarray(boxes, dtype=np.float32).reshape(-1, 4)
    height, width = shape[:2]
    bad = ~np.isfinite(boxes).all(axis=1) | (boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1])
    bad |= (boxes[:, 0] < 0) | (boxes[:, 1] < 0) | (boxes[:, 2] > width) | (boxes[:, 3] > height)
    if bad.any():
        raise ValueError(f"image {index}: box {boxes[bad][0].tolist()} is empty or outside the {width}x{height} frame")
    return boxes


def _per_frame(rows: torch.Tensor, boxes_per_frame: Sequence[torch.Tensor]) -> tuple[torch.Tensor, ...]:
    """The pooled rows of a batch cut per frame: the box head's matrix products then run on one frame's rows, so a
    frame's features and scores never depend on the frames batched with it (a product over more rows may sum in
    another order: a chunk with one pair fewer would change its neighbours' last bits)."""
    return rows.split([len(b) for b in boxes_per_frame])


def _same_shape_batches(frames: list[np.ndarray], batch_size: int) -> Iterator[list[np.ndarray]]:
    """Consecutive runs of equal-shape frames, at most batch_size long: padding never differs from one-by-one."""
    batch: list[np.ndarray] = []
    for frame in frames:
        if batch and (len(batch) == batch_size or frame.shape != batch[0].shape):
            yield batch
            batch = []
        batch.append(frame)
    if batch:
        yield batch


def _contiguous(features: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """FPN maps in the default layout: roi_align would otherwise copy each map on every call."""
    return {name: tensor.contiguous() for name, tensor in features.items()}


__all__ = ["RegionDetector", "detector_model", "load_detector", "load_region_source"]
