"""The ALFRED-fc output format (docs/format.md), declared once: the files of a finished build, the
fields of its line files with their types, its region arrays with dtype and per-row shape, and their readers.

The build writes what this declares, the loader, ``inspect`` and ``export`` read through it, and ``alfredfc
validate`` derives its schema, shape and dtype checks from it, so a field or an array added here is added to all of
them. A sample line is ``Sample`` (its fields, in order, are the line's), which the sampler
(``alfredfc.stages.samples``) makes.
"""

from __future__ import annotations

import json
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from alfredfc.boxes import GEOMETRY_DIM
from alfredfc.dataset.io import read_jsonl
from alfredfc.errors import DatasetError

FORMAT_VERSION = 3  # 2: pairs.jsonl has mask_confidence and mask_uncertain; 3: pairs and rejects have placement
SPLITS = ("train", "val", "test")
FRAMES = ("target", "destination")  # a region's frame; regions/frame.npy holds its index here
FEATURE_DIM = 1024  # a region's feature: the detector's ReLU(fc6) (torchvision's TwoMLPHead)
FEATURE_DTYPES = ("float16", "float32")  # output.features_dtype; the manifest's features_dtype names the build's
# pairs.jsonl mask_method: the replay's instance mask, the estimate, or a Mask R-CNN's mask (mask.source = "detector")
REPLAY_MASK, ESTIMATED_MASK, DETECTED_MASK = "replay", "estimated", "detected"
MASK_METHODS = (REPLAY_MASK, ESTIMATED_MASK, DETECTED_MASK)

MANIFEST = "manifest.json"
PAIRS = "pairs.jsonl"
REJECTS = "rejects.jsonl"
WORK = ".work"  # a build's unfinished work (alfredfc.stages.outdir, .chunks): never part of a dataset
ENTRIES = (MANIFEST, PAIRS, REJECTS, "samples", "regions", "images", WORK)  # everything a build puts in OUT

MANIFEST_KEYS = (
    "name",
    "version",
    "format_version",
    "created_by",
    "recipe",
    "seed",
    "source",
    "detector",
    "counts",
    "shortfalls",
    "files",
)  # every manifest has them (a build's has more: docs/format.md)
PAIR_FIELDS = {
    "pair_index": int,
    "episode": str,
    "placement": int,
    "alfred_split": str,
    "scene": int,
    "object_type": str,
    "receptacle_type": str,
    "target_image": str,
    "destination_image": str,
    "target_box": list,
    "destination_box": list,
    "mask_method": str,
    "mask_confidence": float,
    "mask_uncertain": bool,
    "target_regions": list,
    "destination_regions": list,
    "instructions": list,
    "images": dict,
}

# only in some lines: a pick-two pair whose replay shows the target type's other object in the target frame has its
# box(es) [[x1, y1, x2, y2], ...]: a region overlapping one is no clear miss (stages/label.py other_referent)
OPTIONAL_PAIR_FIELDS = {"referent_boxes": list}


@dataclass(frozen=True)
class Sample:
    """One line of ``samples/<split>.jsonl`` (field order is the line's key order)."""

    sample_id: str
    split: str
    episode: str
    repeat_idx: int
    instruction: str
    instruction_episode: str
    target_region: int
    destination_region: int
    target_iou: float
    destination_iou: float
    y_targ: int
    y_dest: int
    y: int
    negative_kind: str  # 'none' for positives


SAMPLE_FIELDS = typing.get_type_hints(Sample)


@dataclass(frozen=True)
class RegionArray:
    """``regions/<name>.npy``: one row per region, every array the same rows."""

    name: str
    dtype: str | None  # None: the build's output.features_dtype
    shape: tuple[int, ...] = ()  # of one row

    def dtype_of(self, features_dtype: str) -> np.dtype:
        return np.dtype(features_dtype if self.dtype is None else self.dtype)

    @property
    def floating(self) -> bool:
        """Float values, so NaN and infinities can hide in them."""
        return self.dtype is None or np.issubdtype(np.dtype(self.dtype), np.floating)

    @property
    def file(self) -> str:
        return f"regions/{self.name}.npy"


REGIONS = {
    array.name: array
    for array in (
        RegionArray("features", None, (FEATURE_DIM,)),
        RegionArray("boxes", "float32", (4,)),  # (x1, y1, x2, y2) in frame pixels
        RegionArray("geometry", "float32", (GEOMETRY_DIM,)),  # alfredfc.boxes.box_geometry
        RegionArray("scores", "float32"),  # the detector's, descending within a frame
        RegionArray("classes", "int64"),
        RegionArray("pair_index", "int32"),
        RegionArray("frame", "uint8"),  # index into FRAMES
        RegionArray("iou", "float32"),  # with the frame's ground-truth box
    )
}


def samples_file(split: str) -> str:
    return f"samples/{split}.jsonl"


def image_files(pair_index: int, target_suffix: str) -> dict[str, str]:
    """The pair's ``images`` entry: the target frame keeps its source's suffix, the masked destination is a PNG."""
    return {
        "target": f"images/{pair_index:06d}-target{target_suffix}",
        "destination": f"images/{pair_index:06d}-destination.png",
    }


def output_files(out: Path) -> list[str]:
    """The files a finished build's manifest lists (all but the manifest), in the manifest's order."""
    files = [PAIRS, REJECTS] + [samples_file(split) for split in SPLITS] + [a.file for a in REGIONS.values()]
    return files + sorted(p.relative_to(out).as_posix() for p in (out / "images").iterdir())


def signed_files(out: Path) -> list[str]:
    """The files of ``out`` that its manifest must list: every file but the manifest, ``.work/`` and temporaries."""
    return [
        p.relative_to(out).as_posix()
        for p in out.rglob("*")
        if p.is_file() and ".tmp-" not in p.name and p.relative_to(out).parts[0] not in (MANIFEST, WORK)
    ]


def read_manifest(out: Path) -> dict:
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no manifest: {out} is not a finished alfredfc build")
    try:
        manifest = json.loads(path.read_bytes())
    except ValueError as error:  # truncated or not UTF-8
        raise DatasetError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(manifest, dict):
        raise DatasetError(f"{path}: the top level is {type(manifest).__name__}, not an object")
    return manifest


def sample_pair_index(sample: Mapping, pair_of_row: np.ndarray) -> int:
    """The ``pair_index`` of a sample line: that of its target region's row (``pair_of_row`` is
    ``regions/pair_index.npy``; the destination region is a row of the same pair). This is how a sample joins its
    pair, in one lookup: an episode may give several pairs, so its name is not a pair's key."""
    return int(pair_of_row[sample["target_region"]])


def load_region_array(root: Path, name: str) -> np.ndarray:
    """One ``regions/<name>.npy``, memory-mapped, never unpickled; DatasetError when it is not there."""
    path = Path(root) / REGIONS[name].file
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    return np.load(path, mmap_mode="r", allow_pickle=False)


@dataclass(frozen=True)
class Contents:
    """Manifest, pairs and samples of one output; region arrays are loaded on demand (they can be large)."""

    root: Path
    manifest: dict
    pairs: tuple[dict, ...]
    samples: dict[str, tuple[dict, ...]]  # split -> rows, in file order

    def pair_by_index(self) -> dict[int, dict]:
        return {pair["pair_index"]: pair for pair in self.pairs}

    def sample_pairs(self, samples: Sequence[dict]) -> list[dict]:
        """The pair of each sample line, in order (``sample_pair_index``)."""
        by_index, pair_of_row = self.pair_by_index(), load_region_array(self.root, "pair_index")
        return [by_index[sample_pair_index(sample, pair_of_row)] for sample in samples]

    def all_samples(self) -> list[dict]:
        return [row for split in SPLITS for row in self.samples[split]]

    def rejects(self) -> list[dict]:
        return read_jsonl(self.root / REJECTS)


def load_contents(out: Path) -> Contents:
    """Manifest, pairs.jsonl and samples/*.jsonl; a missing or malformed file raises with its path."""
    out = Path(out)
    manifest = read_manifest(out)
    pairs = tuple(read_jsonl(out / PAIRS))
    samples = {split: tuple(read_jsonl(out / samples_file(split))) for split in SPLITS}
    return Contents(out, manifest, pairs, samples)
