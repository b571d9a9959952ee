"""The build recipe (recipes/alfred-fc.toml, recipes/demo.toml): what ``alfredfc build`` makes and how.

Every section of it is here, with its choice lists, as plain data (no torch, no detector): the stages read their
section (``[mask]`` the mask stage, ``[samples]`` the sampler, ``[split]`` the splitter...), the commands take their
flags' choices from here, and ``[detector]`` is ``alfredfc.recipe.detector.DetectorConfig``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from alfredfc.alfred.types import TASK_TYPES, TRAIN_VALID_SPLITS
from alfredfc.dataset.format import FEATURE_DTYPES, SPLITS
from alfredfc.dataset.kinds import NEGATIVE_KINDS
from alfredfc.recipe import check_choice, parse_section, ranged, seed_field
from alfredfc.recipe.detector import DetectorConfig
from alfredfc.region_sources import REGION_SOURCES

FILLS = ("zeros", "mean", "inpaint")  # what replaces the placed object's pixels (alfredfc.stages.mask)
# what masks the placed object where no replay mask exists: the estimate from the frames, or a Mask R-CNN file's mask
MASK_SOURCES = ("estimate", "detector")
UNCERTAIN_POLICIES = ("reject", "keep")  # what happens to an estimated mask below min_confidence
GROUP_BY = ("task", "episode", "scene")  # what never straddles two splits (alfredfc.stages.split)
# what a region's feature is (alfredfc.stages.features): the region source's fc6 (the paper's), or, for checks of
# the trainer, a seeded vector naming the region's ALFRED type, or nothing (the blind control)
FEATURE_SOURCES = ("fc6", "type-embedding", "zeros")


@dataclass(frozen=True)
class SourceConfig:
    """``[source]``: the ALFRED episodes the build reads."""

    alfred_splits: tuple[str, ...] = TRAIN_VALID_SPLITS
    task_types: tuple[str, ...] = TASK_TYPES


@dataclass(frozen=True)
class RegionsConfig:
    """``[regions]``: where the regions come from (the detector, or every object of the replay instance masks)."""

    source: str = "fasterrcnn_resnet50_fpn"  # one of REGION_SOURCES (alfredfc.region_sources)
    # pixels an object needs to count as visible (oracle; pick-two referents)
    oracle_min_area: int = ranged(16, "pixel_area")
    features: str = "fc6"  # one of FEATURE_SOURCES: the detector's fc6, or (checks) type-embedding | zeros
    feature_noise: float = ranged(
        0.0, "noise_scale"
    )  # type-embedding: Gaussian noise, in units of the embedding's scale

    def __post_init__(self) -> None:
        check_choice("regions.source", self.source, tuple(REGION_SOURCES))
        check_choice("regions.features", self.features, FEATURE_SOURCES)
        if self.feature_noise and self.features != "type-embedding":
            raise ValueError(f"regions.feature_noise is for features = 'type-embedding', not {self.features!r}")

    @property
    def oracle(self) -> bool:
        """Boxes from the replay instance masks (every visible object) rather than from detection."""
        return REGION_SOURCES[self.source].oracle


def feature_description(recipe: Mapping) -> str:
    """What a build's region features are, from its manifest's recipe (a build from before the key: fc6), in the
    words ``stats`` and the report show."""
    regions = recipe.get("regions") or {}
    features = regions.get("features", "fc6")
    if features == "type-embedding":
        return f"type-embedding, noise {regions.get('feature_noise', 0)} (ours, a check: each names its region's type)"
    if features == "zeros":
        return "zeros (ours, the blind control: they carry nothing)"
    return "fc6 of the region source (the paper's)"


@dataclass(frozen=True)
class OutputConfig:
    """``[output]``: how the arrays are stored."""

    features_dtype: str = "float32"  # one of FEATURE_DTYPES

    def __post_init__(self) -> None:
        check_choice("output.features_dtype", self.features_dtype, FEATURE_DTYPES)


@dataclass(frozen=True)
class MaskConfig:
    """The recipe's ``[mask]`` section: how the placed object is filled, and what an uncertain estimate becomes."""

    fill: str = "zeros"  # one of FILLS
    min_confidence: float = ranged(0.75, "fraction")  # an estimated mask below it is uncertain
    uncertain: str = "reject"  # one of UNCERTAIN_POLICIES: reject the pair at stage mask, or keep it flagged
    source: str = "estimate"  # one of MASK_SOURCES (alfredfc.stages.mask_detected for "detector")

    def __post_init__(self) -> None:
        check_choice("mask.fill", self.fill, FILLS)
        check_choice("mask.source", self.source, MASK_SOURCES)
        check_choice("mask.uncertain", self.uncertain, UNCERTAIN_POLICIES)


REGION_NEGATIVE_SIDES = ("both-candidates", "target", "destination", "either")
INSTRUCTION_PARTNERS = ("disjoint-types", "other-type-pair")
# which clear miss a region negative takes: any at random (the paper names no rule), or, ours, the one nearest in
# box area to the true region, so that a box's size does not give the answer away (issue 35)
CLEAR_MISSES = ("random", "area-matched")
# how builds made negatives before region_negative and instruction_partners were recipe keys
EARLIER_RULES = {"region_negative": "either", "instruction_partners": "disjoint-types"}


@dataclass(frozen=True)
class SampleConfig:
    """The build recipe's ``[samples]`` section: how regions are labelled and samples drawn."""

    positive_iou: float = ranged(0.7, "fraction")
    negative_iou: float = ranged(0.3, "fraction")
    # distinct positive region pairs one instruction may be used with
    max_positives_per_instruction: int = ranged(4, "positives_per_instruction")
    balance_ratio: float = ranged(1.0, "balance")  # negatives per positive
    region_negative: str = "both-candidates"  # which candidates a region negative replaces (REGION_NEGATIVE_SIDES)
    instruction_partners: str = "disjoint-types"  # episodes a swapped instruction may come from
    clear_miss: str = "random"  # one of CLEAR_MISSES: which clear miss a negative takes
    negative_kinds: Mapping[str, float] = field(  # kind name -> proportion; equal by default
        default_factory=lambda: {kind.name: 1 / len(NEGATIVE_KINDS) for kind in NEGATIVE_KINDS}
    )

    def __post_init__(self) -> None:
        if not 0 <= self.negative_iou < self.positive_iou <= 1:
            raise ValueError(
                f"need 0 <= negative_iou < positive_iou <= 1, got {self.negative_iou}, {self.positive_iou}"
            )
        names = tuple(kind.name for kind in NEGATIVE_KINDS)
        unknown = sorted(set(self.negative_kinds) - set(names))
        if unknown or not self.negative_kinds:
            raise ValueError(f"negative_kinds must be a non-empty subset of {names}, got {unknown or '{}'}")
        if any(weight < 0 for weight in self.negative_kinds.values()) or sum(self.negative_kinds.values()) <= 0:
            raise ValueError(
                f"negative_kinds proportions must be >= 0 with a positive sum: {dict(self.negative_kinds)}"
            )
        if self.region_negative not in REGION_NEGATIVE_SIDES:
            raise ValueError(
                f"region_negative {self.region_negative!r} is not one of {', '.join(REGION_NEGATIVE_SIDES)}"
            )
        if self.instruction_partners not in INSTRUCTION_PARTNERS:
            raise ValueError(
                f"instruction_partners {self.instruction_partners!r} is not one of {', '.join(INSTRUCTION_PARTNERS)}"
            )

        check_choice("samples.clear_miss", self.clear_miss, CLEAR_MISSES)

    def region_sides(self) -> tuple[tuple[int, int], ...]:
        """The (target, destination) region labels of a negative with clear misses (``SampleKind.regions`` None)."""
        return {
            "both-candidates": ((0, 0),),
            "target": ((0, 1),),
            "destination": ((1, 0),),
            "either": ((0, 1), (1, 0)),
        }[self.region_negative]

    def partners(self, image_types: tuple[str, str], instruction_types: tuple[str, str]) -> bool:
        """Whether an instruction of an episode of ``instruction_types`` may be swapped onto ``image_types``."""
        if self.instruction_partners == "disjoint-types":
            return image_types[0] != instruction_types[0] and image_types[1] != instruction_types[1]
        return image_types != instruction_types

    @classmethod
    def of_build(cls, section: Mapping) -> SampleConfig:
        """The rules a finished build was made with, from its manifest's ``[samples]``: a build whose recipe lacks
        a key predates it and followed ``EARLIER_RULES``, so checking it by today's defaults would be wrong."""
        return parse_section(cls, {**EARLIER_RULES, **section}, "manifest.json recipe [samples]")


@dataclass(frozen=True)
class SplitConfig:
    """The build recipe's ``[split]`` section: what never straddles splits, where they come from, their sizes."""

    group_by: str = "task"
    train_sources: tuple[str, ...] = ("train",)  # ALFRED splits that feed train and val
    test_sources: tuple[str, ...] = ("valid_seen", "valid_unseen")
    sizes: Mapping[str, int] = field(default_factory=lambda: {"train": 4420, "val": 642, "test": 686})

    def __post_init__(self) -> None:
        if set(self.sizes) != set(SPLITS) or any(int(n) < 0 for n in self.sizes.values()):
            raise ValueError(f"sizes must give a count >= 0 for exactly {SPLITS}, got {dict(self.sizes)}")
        if self.group_by not in GROUP_BY:
            raise ValueError(f"group_by must be one of {GROUP_BY}, got {self.group_by!r}")
        overlap = set(self.train_sources) & set(self.test_sources)
        if overlap:
            raise ValueError(f"ALFRED split(s) {sorted(overlap)} are in both train_sources and test_sources")


@dataclass(frozen=True)
class BuildRecipe:
    name: str = "ALFRED-fc"
    version: str = "2.0"
    seed: int = seed_field()  # of every random draw of the build (sampling and splitting)
    source: SourceConfig = field(default_factory=SourceConfig)
    mask: MaskConfig = field(default_factory=MaskConfig)
    regions: RegionsConfig = field(default_factory=RegionsConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    samples: SampleConfig = field(default_factory=SampleConfig)
    split: SplitConfig = field(default_factory=SplitConfig)
