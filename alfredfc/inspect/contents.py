"""Reading a finished output folder (the README's "Output format") into plain rows and memory-mapped arrays."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from alfredfc.dataset.io import read_jsonl, read_manifest

SPLITS = ("train", "val", "test")
REGION_ARRAYS = ("features", "boxes", "geometry", "scores", "classes", "pair_index", "frame", "iou")


@dataclass(frozen=True)
class Contents:
    """Manifest, pairs and samples of one output; region arrays are loaded on demand (they can be large)."""

    root: Path
    manifest: dict
    pairs: tuple[dict, ...]
    samples: dict[str, tuple[dict, ...]]  # split -> rows, in file order

    def pair_by_episode(self) -> dict[str, dict]:
        return {pair["episode"]: pair for pair in self.pairs}

    def all_samples(self) -> list[dict]:
        return [row for split in SPLITS for row in self.samples[split]]

    def rejects(self) -> list[dict]:
        return read_jsonl(self.root / "rejects.jsonl")


def samples_path(out: Path, split: str) -> Path:
    return out / "samples" / f"{split}.jsonl"


def region_path(out: Path, name: str) -> Path:
    return out / "regions" / f"{name}.npy"


def load_contents(out: Path) -> Contents:
    """Manifest, pairs.jsonl and samples/*.jsonl; a missing or malformed file raises with its path."""
    out = Path(out)
    manifest = read_manifest(out)
    pairs = tuple(read_jsonl(out / "pairs.jsonl"))
    samples = {split: tuple(read_jsonl(samples_path(out, split))) for split in SPLITS}
    return Contents(out, manifest, pairs, samples)


def load_region_array(out: Path, name: str) -> np.ndarray:
    """One ``regions/<name>.npy``, memory-mapped, never unpickled."""
    return np.load(region_path(Path(out), name), mmap_mode="r", allow_pickle=False)


def samples_frame(out: Path):
    """Every sample of every split as a pandas DataFrame, with its image pair's fields joined in.

    One row per sample: the sample line's fields plus ``scene``, ``alfred_split``, ``object_type``,
    ``receptacle_type``, ``mask_method`` and ``pair_index`` of the pair its regions come from: the table to slice
    and group when looking at what a build made (``frame.groupby(["split", "negative_kind"]).size()``).
    """
    import pandas as pd

    contents = load_contents(out)
    pair_fields = ["episode", "pair_index", "scene", "alfred_split", "object_type", "receptacle_type", "mask_method"]
    pairs = pd.DataFrame([{name: pair[name] for name in pair_fields} for pair in contents.pairs], columns=pair_fields)
    samples = pd.DataFrame(contents.all_samples())
    if samples.empty:
        return samples
    return samples.merge(pairs, on="episode", how="left", validate="many_to_one")
