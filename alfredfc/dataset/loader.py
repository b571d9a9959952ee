"""``FetchCarryDataset``: the samples of one split of a built ALFRED-fc dataset (``OUT/``) as a torch Dataset.

Region arrays are memory-mapped (``np.load(mmap_mode='r')``), so opening a dataset reads only the JSONL files.
An item carries the instruction text, the target and destination candidates, the first ``context_regions`` regions
(highest detector score first) of the target frame and of the destination frame, and the labels. For an
instruction negative the regions are those of ``episode`` and only the instruction comes from elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from alfredfc.boxes import GEOMETRY_DIM
from alfredfc.dataset.format import MANIFEST, PAIR_FIELDS, PAIRS, SAMPLE_FIELDS, SPLITS, load_region_array, samples_file
from alfredfc.dataset.io import read_jsonl
from alfredfc.errors import DatasetError
from alfredfc.model.inputs import Regions, SampleBatch, Text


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
        raise DatasetError(f"{Path(root) / 'regions'}: features {features.shape} and geometry {geometry.shape} "
                           f"are not [R, D] and [R, {GEOMETRY_DIM}]")
    return arrays


def split_instructions(root: Path, split: str = "train") -> list[str]:
    """Instruction texts of one split of a build or an export (the tokenizer is trained on the train split's)."""
    if is_export(root):
        from alfredfc.export.reader import export_instructions

        return export_instructions(root, split)
    return [s["instruction"] for s in read_jsonl(Path(root) / samples_file(split), SAMPLE_FIELDS)]


def is_export(root: Path) -> bool:
    """Whether ``root`` is an ``alfredfc export`` folder (Parquet + card) rather than a build."""
    from alfredfc.export.layout import EXPORT_JSON

    return (Path(root) / EXPORT_JSON).is_file()


def open_split(root: Path, split: str, context_regions: int) -> Dataset:
    """One split of a build (``FetchCarryDataset``) or of an export (``ExportDataset``, same items)."""
    if is_export(root):
        from alfredfc.export.reader import ExportDataset

        return ExportDataset(root, split, context_regions)
    return FetchCarryDataset(root, split, context_regions)


def identity_file(root: Path) -> Path:
    """The file whose sha256 identifies a dataset for a training run: the build's manifest or the export's."""
    from alfredfc.export.layout import EXPORT_JSON

    return Path(root) / (EXPORT_JSON if is_export(root) else MANIFEST)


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


class FetchCarryDataset(Dataset):
    def __init__(self, root: Path, split: str, context_regions: int):
        if split not in SPLITS:
            raise ValueError(f"split {split!r} is not one of {', '.join(SPLITS)}")
        self.root = Path(root)
        self.context_regions = context_regions
        self.arrays = load_region_arrays(self.root)
        pairs_path = self.root / PAIRS
        self.pairs = {p["episode"]: p for p in read_jsonl(pairs_path, PAIR_FIELDS)}
        samples_path = self.root / samples_file(split)
        self.samples = read_jsonl(samples_path, SAMPLE_FIELDS)
        rows = self.arrays["features"].shape[0]
        for number, sample in enumerate(self.samples, 1):
            pair = self.pairs.get(sample["episode"])
            if pair is None:
                raise DatasetError(f"{samples_path}:{number}: episode {sample['episode']!r} not in {pairs_path}")
            for key, frame in (("target_region", "target_regions"), ("destination_region", "destination_regions")):
                start, stop = pair[frame]
                if not (0 <= start <= sample[key] < stop <= rows):
                    raise DatasetError(f"{samples_path}:{number}: {key} {sample[key]} is outside the pair's "
                                       f"{frame} [{start}, {stop}) or the {rows} region rows")

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index: int) -> FetchCarryItem:
        sample = self.samples[index]
        pair = self.pairs[sample["episode"]]
        return FetchCarryItem(
            sample_id=sample["sample_id"],
            instruction=sample["instruction"],
            target=region_arrays(self.arrays, np.array([sample["target_region"]]), 1),
            destination=region_arrays(self.arrays, np.array([sample["destination_region"]]), 1),
            target_context=frame_context(self.arrays, pair["target_regions"], self.context_regions),
            destination_context=frame_context(self.arrays, pair["destination_regions"], self.context_regions),
            y_targ=int(sample["y_targ"]),
            y_dest=int(sample["y_dest"]),
            y=int(sample["y"]),
        )


def stack_region_arrays(parts: list[RegionArrays]) -> Regions:
    return Regions(
        torch.from_numpy(np.stack([p.features for p in parts])),
        torch.from_numpy(np.stack([p.geometry for p in parts])),
        torch.from_numpy(np.stack([p.mask for p in parts])),
    )


def collate(items: list[FetchCarryItem], tokenize) -> SampleBatch:
    """Items -> a SampleBatch; ``tokenize(list of str) -> Text`` pads the batch's instructions."""
    text: Text = tokenize([item.instruction for item in items])

    def labels(name: str) -> torch.Tensor:
        return torch.tensor([getattr(item, name) for item in items], dtype=torch.long)

    return SampleBatch(
        text=text,
        target=stack_region_arrays([i.target for i in items]),
        destination=stack_region_arrays([i.destination for i in items]),
        target_context=stack_region_arrays([i.target_context for i in items]),
        destination_context=stack_region_arrays([i.destination_context for i in items]),
        y_targ=labels("y_targ"),
        y_dest=labels("y_dest"),
        y=labels("y"),
    )
