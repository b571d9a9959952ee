"""The detector-training recipe (recipes/detector.toml, recipes/detector-demo.toml) of ``alfredfc detector train``."""

from __future__ import annotations

from dataclasses import dataclass, field

from alfredfc.detector.model import DetectorConfig
from alfredfc.recipe import check_choice, subsection

OPTIMIZERS = ("sgd", "adamw")

# [model]: the trained detector's architecture, the part of the build's [detector] it fixes
DetectorModelConfig = subsection(DetectorConfig, ("backbone", "min_size", "max_size"), "DetectorModelConfig")


@dataclass(frozen=True)
class DetectionDataConfig:
    """``[data]``: the replayed frames trained on."""

    alfred_splits: tuple[str, ...] = ("train",)
    task_types: tuple[str, ...] = ("pick_and_place_simple",)
    frame_stride: int = 5  # every Nth frame of each replayed episode, plus the pair's two frames
    min_area: int = 16  # visible pixels an object needs to get a box


@dataclass(frozen=True)
class DetectorTrainConfig:
    """``[train]``: the optimisation."""

    iterations: int = 20000
    batch_size: int = 4  # frames per step
    optimizer: str = "sgd"  # one of OPTIMIZERS
    learning_rate: float = 0.01
    momentum: float = 0.9  # sgd only
    weight_decay: float = 0.0001
    warmup_iterations: int = 500
    horizontal_flip: bool = True
    box_batch_size_per_image: int = 512
    rpn_post_nms_top_n_train: int = 2000
    checkpoint_every: int = 500
    device: str = "cpu"

    def __post_init__(self) -> None:
        check_choice("train.optimizer", self.optimizer, OPTIMIZERS)


@dataclass(frozen=True)
class DetectorTrainRecipe:
    name: str = "alfredfc-detector"
    seed: int = 0
    data: DetectionDataConfig = field(default_factory=DetectionDataConfig)
    model: DetectorModelConfig = field(default_factory=DetectorModelConfig)
    train: DetectorTrainConfig = field(default_factory=DetectorTrainConfig)
