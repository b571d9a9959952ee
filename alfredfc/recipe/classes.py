"""What a ``detector.classes`` value names, torch-free (``scan`` and ``stats`` read it without a detector): a preset
(``alfredfc.recipe.published.CLASS_PRESETS``: moca, et, alfworld-objects, ...), which wins over a file of that name
in the working folder (write its absolute path), or a class-names file.

Class-names file format (written beside trained weights, read by ``--detector-classes``): UTF-8 text, one class
name per line, line 0 is ``__background__`` (torchvision's class index 0), line i is the name of class index i.
Names may repeat (COCO's ``N/A`` placeholders do); empty lines are not allowed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from alfredfc.dataset.io import write_text_atomic
from alfredfc.errors import DetectorWeightsError
from alfredfc.recipe.flags import RecipeFlag
from alfredfc.recipe.published import BACKGROUND, CLASS_PRESETS, COCO_CLASSES

# the flags of the recipe's detector file and its class names (build; scan and stats read the classes' coverage)
DETECTOR_FILE_FLAGS = (
    RecipeFlag(
        "--detector-weights",
        "detector.weights",
        {"help": "a torchvision Faster or Mask R-CNN state dict (.pth: yours, MOCA's, E.T.'s, ALFWorld's, FILM's)"},
    ),
    RecipeFlag(
        "--detector-classes",
        "detector.classes",
        {"help": f"class names of those weights: a preset ({', '.join(CLASS_PRESETS)}) or a file, one per line"},
    ),
)


def load_class_names(path: Path) -> tuple[str, ...]:
    """Read a class-names file (format in the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise DetectorWeightsError(f"{path}: class-names file not found")
    names = tuple(path.read_text(encoding="utf-8").splitlines())
    if len(names) < 2 or names[0] != BACKGROUND:
        raise DetectorWeightsError(
            f"{path}: a class-names file needs line 0 = {BACKGROUND!r} and at least one class after it"
        )
    empty = [i for i, name in enumerate(names) if not name.strip()]
    if empty:
        raise DetectorWeightsError(f"{path}: empty class name on line {empty[0]}")
    return names


def save_class_names(path: Path, names: Sequence[str]) -> None:
    """Write a class-names file; ``names[0]`` must be ``__background__``."""
    names = tuple(names)
    if len(names) < 2 or names[0] != BACKGROUND:
        raise ValueError(f"class names must start with {BACKGROUND!r} and hold at least one class, got {names[:3]}")
    if any(not name.strip() or "\n" in name for name in names):
        raise ValueError("class names must be non-empty single lines")
    write_text_atomic(Path(path), "\n".join(names) + "\n")


def class_names(classes: Path | None, weights: Path | None) -> tuple[tuple[str, ...], str | None]:
    """The class names of ``classes`` (a preset name or a file; None: the file beside ``weights``) and the preset's
    name (None for a file)."""
    if classes is not None and str(classes) in CLASS_PRESETS:
        return CLASS_PRESETS[str(classes)].names, str(classes)
    path = Path(classes) if classes is not None else Path(weights).with_suffix(".classes.txt")
    if classes is None and not path.is_file():
        raise DetectorWeightsError(
            f"{path}: class-names file for {weights} not found; put it there or pass --detector-classes FILE or a "
            f"preset ({', '.join(CLASS_PRESETS)})"
        )
    return load_class_names(path), None


def recipe_class_names(config) -> tuple[tuple[str, ...], str]:
    """The class names a build with this ``[detector]`` section (``DetectorConfig``) labels regions with, read
    without loading the detector, and what they are (``coco``, the preset's name or the file's path). Without
    classes or weights the build reads torchvision's COCO file (``COCO_CLASSES``)."""
    if config.classes is None and (config.weights is None or config.random_init):
        return COCO_CLASSES, "coco"
    names, preset = class_names(config.classes, config.weights)
    return names, preset or str(config.classes or Path(config.weights).with_suffix(".classes.txt"))


def described_class_names(detector: dict) -> tuple[tuple[str, ...], str] | None:
    """The class names a build's manifest ``detector`` section (``RegionDetector.describe``) says it used, and what
    they are; None where they cannot be read back (a class-names file no longer where the build read it)."""
    if detector.get("classes_preset"):
        return CLASS_PRESETS[detector["classes_preset"]].names, detector["classes_preset"]
    path = detector.get("classes_path")
    if path is None and detector.get("weights_source") == "file":
        path = str(Path(detector["weights_path"]).with_suffix(".classes.txt"))
    if path is None:  # torchvision's COCO file, or a random init without class names
        return COCO_CLASSES, "coco"
    return (load_class_names(Path(path)), path) if Path(path).is_file() else None
