"""The detector's sections: the build recipe's ``[detector]`` (``DetectorConfig``, what every region source is
loaded with) and the detector-training recipe (recipes/detector.toml, recipes/detector-demo.toml) of ``alfredfc
detector train``. Plain data, no torch: commands, the recipe reader and the region-source registry read them
without loading a detector."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

from alfredfc.alfred.types import TASK_TYPES
from alfredfc.recipe import check_choice, ranged, seed_field, subsection

# "resnet50" is torchvision's fasterrcnn_resnet50_fpn (v1); the smaller ones are the same FasterRCNN (FPN, RPN,
# TwoMLPHead with its 1024-d fc6) on a smaller ResNet, for detectors trained in minutes on a CPU (the demo).
BACKBONES = ("resnet50", "resnet34", "resnet18")
# the autocast dtype of the backbone + FPN per device type (detector.amp); detector.model makes them torch dtypes
AMP_PRECISIONS = {"cuda": "float16", "cpu": "bfloat16"}
# what runs the backbone + FPN: torch (the loaded model), or on the CPU ONNX Runtime or OpenVINO
# (alfredfc/detector/onnxruntime.py, openvino.py; detector.model.RUNTIMES); the name's tail is the precision
BACKENDS = ("torch", "onnxruntime-int8", "onnxruntime-f32", "openvino-int8", "openvino-bf16", "openvino-f32")


def _fasterrcnn(option: str, default, bound: str):
    """A DetectorConfig field that is torchvision FasterRCNN's keyword ``option`` (``load_detector`` passes it on),
    in the range of the row ``bound`` of the table of bounds."""
    return ranged(default, bound, fasterrcnn=option)


@dataclass(frozen=True)
class DetectorConfig:
    """The build recipe's ``[detector]`` section; ``weights``/``classes`` are None (empty in TOML) when not given."""

    weights: Path | None = None
    classes: Path | None = None
    random_init: bool = False
    min_size: int = _fasterrcnn("min_size", 800, "detector_side")
    max_size: int = _fasterrcnn("max_size", 1333, "detector_side")
    score_threshold: float = _fasterrcnn("box_score_thresh", 0.05, "fraction")
    nms_threshold: float = _fasterrcnn("box_nms_thresh", 0.5, "fraction")
    max_regions: int = _fasterrcnn("box_detections_per_img", 100, "regions_per_frame")  # K per image
    rpn_post_nms_top_n: int = _fasterrcnn("rpn_post_nms_top_n_test", 1000, "proposals")
    batch_size: int = ranged(4, "detector_batch")
    device: str = "cpu"
    seed: int = seed_field()  # used by random_init only
    backbone: str = "resnet50"  # one of BACKBONES; must match the weights
    amp: bool = False  # autocast of the backbone + FPN: float16 on cuda, bfloat16 on cpu
    backend: str = "torch"  # one of BACKENDS
    # int8 backends: frames of the root being built that set the activation ranges
    calibration_frames: int = ranged(32, "calibration_frames")

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"detector backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.backend != "torch" and (self.amp or self.device.split(":")[0] != "cpu"):
            raise ValueError(
                f"detector backend {self.backend!r} runs on the cpu without amp "
                f"(got device {self.device!r}, amp {self.amp})"
            )
        if not isinstance(self.amp, bool):
            raise ValueError(f"detector amp must be true or false, got {self.amp!r}")
        if self.amp and self.device.split(":")[0] not in AMP_PRECISIONS:
            raise ValueError(f"detector amp runs on {sorted(AMP_PRECISIONS)} devices, got device {self.device!r}")
        if self.backbone not in BACKBONES:
            raise ValueError(f"detector backbone must be one of {BACKBONES}, got {self.backbone!r}")
        positive = ("min_size", "max_size", "max_regions", "rpn_post_nms_top_n", "batch_size", "calibration_frames")
        for name in positive:
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"detector {name} must be a positive integer, got {getattr(self, name)!r}")
        if self.max_size < self.min_size:
            raise ValueError(f"detector max_size {self.max_size} is below min_size {self.min_size}")
        for name in ("score_threshold", "nms_threshold"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"detector {name} must lie in [0, 1], got {getattr(self, name)!r}")

    def fasterrcnn_options(self) -> dict[str, object]:
        """FasterRCNN's keyword arguments that this config sets."""
        return {f.metadata["fasterrcnn"]: getattr(self, f.name) for f in fields(self) if "fasterrcnn" in f.metadata}


OPTIMIZERS = ("sgd", "adamw")

# [model]: the trained detector's architecture, the part of the build's [detector] it fixes
DetectorModelConfig = subsection(DetectorConfig, ("backbone", "min_size", "max_size"), "DetectorModelConfig")


@dataclass(frozen=True)
class DetectionDataConfig:
    """``[data]``: the replayed frames trained on."""

    alfred_splits: tuple[str, ...] = ("train",)
    task_types: tuple[str, ...] = TASK_TYPES
    frame_stride: int = ranged(5, "stride")  # every Nth frame of each replayed episode, plus the pair's two frames
    min_area: int = ranged(16, "pixel_area")  # visible pixels an object needs to get a box


@dataclass(frozen=True)
class DetectorTrainConfig:
    """``[train]``: the optimisation."""

    iterations: int = ranged(20000, "steps")
    batch_size: int = ranged(4, "detector_batch")  # frames per step
    optimizer: str = "sgd"  # one of OPTIMIZERS
    learning_rate: float = ranged(0.01, "rate")
    momentum: float = ranged(0.9, "momentum")  # sgd only
    weight_decay: float = ranged(0.0001, "weight")
    warmup_iterations: int = ranged(500, "warmup")
    horizontal_flip: bool = True
    box_batch_size_per_image: int = ranged(512, "sampled_rois")
    rpn_post_nms_top_n_train: int = ranged(2000, "proposals")
    checkpoint_every: int = ranged(500, "interval")
    device: str = "cpu"

    def __post_init__(self) -> None:
        check_choice("train.optimizer", self.optimizer, OPTIMIZERS)


@dataclass(frozen=True)
class DetectorTrainRecipe:
    name: str = "alfredfc-detector"
    seed: int = seed_field()
    data: DetectionDataConfig = field(default_factory=DetectionDataConfig)
    model: DetectorModelConfig = field(default_factory=DetectorModelConfig)
    train: DetectorTrainConfig = field(default_factory=DetectorTrainConfig)
