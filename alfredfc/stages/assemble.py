"""The final files of a build from its finished chunks: ``pairs.jsonl``, ``images/`` and ``regions/*.npy``
(streamed one chunk at a time into memory-mapped arrays), the splits' ``samples/``, and ``manifest.json``."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

import alfredfc
from alfredfc.alfred.walk import EpisodeScan
from alfredfc.boxes import box_areas
from alfredfc.dataset.format import (
    FORMAT_VERSION,
    MANIFEST,
    OPTIONAL_PAIR_FIELDS,
    PAIR_FIELDS,
    PAIRS,
    REGIONS,
    image_files,
    output_files,
    samples_file,
)
from alfredfc.dataset.io import file_checksums, write_bytes_atomic, write_json_atomic, write_jsonl_atomic
from alfredfc.environment import build_environment
from alfredfc.recipe.build import BuildRecipe, OutputConfig, SampleConfig, SplitConfig
from alfredfc.stages.chunks import ChunkStore
from alfredfc.stages.label import other_referent
from alfredfc.stages.samples import PairCandidates
from alfredfc.stages.split import make_splits


def assemble(
    out: Path, store: ChunkStore, chunks: Iterable[int], output: OutputConfig, progress: bool
) -> tuple[list[dict], list[dict]]:
    """pairs.jsonl, images/ and regions/*.npy from the chunks ``chunks`` (all of a build's, or one shard's for
    merge's checks), streaming one chunk at a time; the pairs.jsonl lines and the chunks' reject lines."""
    pairs, rejects = [], []
    for index, entries in store.entries(chunks):
        for entry in entries:
            if "reject" in entry:
                rejects.append(entry["reject"])
            else:
                pairs.append({**entry, "chunk": index})
    total = sum(p["n_target_regions"] + p["n_destination_regions"] for p in pairs)
    features_dtype = output.features_dtype
    dtypes = {name: array.dtype_of(features_dtype) for name, array in REGIONS.items()}
    maps = {
        name: _open_region_array(_assembling(out, array.file), dtypes[name], (total, *array.shape))
        for name, array in REGIONS.items()
    }

    row = 0
    by_chunk: dict[int, list[tuple[int, dict]]] = {}
    for pair_index, pair in enumerate(pairs):
        by_chunk.setdefault(pair["chunk"], []).append((pair_index, pair))
    lines = []
    for index in tqdm(sorted(by_chunk), desc="assemble", unit="chunk", disable=not progress):
        arrays = store.arrays(index)
        for pair_index, pair in by_chunk[index]:
            selected = arrays["slot"] == pair["slot"]
            n = int(selected.sum())
            for name in REGIONS:
                if name == "pair_index":
                    maps[name][row : row + n] = pair_index
                else:
                    maps[name][row : row + n] = arrays[name][selected].astype(dtypes[name], copy=False)
            n_target = pair["n_target_regions"]
            images = _write_pair_images(out, store, index, pair, pair_index)
            lines.append(_pair_line(pair, pair_index, row, n_target, n, images))
            row += n
    for array in maps.values():
        array.flush()
        del array
    maps.clear()
    for array in REGIONS.values():
        _assembling(out, array.file).replace(out / array.file)
    write_jsonl_atomic(out / PAIRS, lines)
    return lines, rejects


def _assembling(out: Path, relative: str) -> Path:
    """Where a region array is filled before it takes its name (a resumed build removes it: ``outdir``)."""
    return out / f"{relative}.tmp"


def _open_region_array(path: Path, dtype, shape: tuple) -> np.memmap:
    """A writable .npy memmap (its folder made) whose blocks are allocated up front: a full disk is then an OSError
    here, not a SIGBUS later when a page of the map is written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        array = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)
        with open(path, "r+b") as f:
            os.posix_fallocate(f.fileno(), 0, os.fstat(f.fileno()).st_size)
    except OSError as error:
        raise OSError(error.errno, error.strerror, str(path)) from error
    return array


def _write_pair_images(out: Path, store: ChunkStore, chunk: int, pair: dict, pair_index: int) -> dict:
    source = Path(pair["target_source"])
    images = image_files(pair_index, source.suffix.lower())
    write_bytes_atomic(out / images["target"], source.read_bytes())
    write_bytes_atomic(out / images["destination"], store.destination(chunk, pair["slot"]))
    return images


ASSEMBLED_FIELDS = ("pair_index", "target_regions", "destination_regions", "images")  # the rest: from the chunk


def _pair_line(pair: dict, pair_index: int, row: int, n_target: int, n: int, images: dict) -> dict:
    line = {
        name: pair[name]
        for name in (*PAIR_FIELDS, *OPTIONAL_PAIR_FIELDS)
        if name not in ASSEMBLED_FIELDS and name in pair
    }
    line.update(
        pair_index=pair_index,
        target_regions=[row, row + n_target],
        destination_regions=[row + n_target, row + n],
        images=images,
    )
    return line


# ---------------------------------------------------------------- split, samples, recall, manifest


def pair_candidates(
    pairs: Sequence[dict], iou: np.ndarray, boxes: np.ndarray, negative_iou: float
) -> list[PairCandidates]:
    """The sampling view of pairs.jsonl lines and regions/iou.npy, boxes.npy (also used by ``alfredfc split``)."""
    candidates = []
    for line in pairs:
        t0, t1 = line["target_regions"]
        d0, d1 = line["destination_regions"]
        referent = (
            None if "referent_boxes" not in line else other_referent(boxes[t0:t1], line["referent_boxes"], negative_iou)
        )
        candidates.append(
            PairCandidates(
                pair_index=line["pair_index"],
                episode=line["episode"],
                alfred_split=line["alfred_split"],
                scene=line["scene"],
                object_type=line["object_type"],
                receptacle_type=line["receptacle_type"],
                instructions=tuple((i["repeat_idx"], i["text"]) for i in line["instructions"]),
                target_rows=np.arange(t0, t1),
                target_ious=np.asarray(iou[t0:t1], np.float64),
                destination_rows=np.arange(d0, d1),
                destination_ious=np.asarray(iou[d0:d1], np.float64),
                target_referent=referent,
                target_areas=box_areas(boxes[t0:t1]),
                destination_areas=box_areas(boxes[d0:d1]),
            )
        )
    return candidates


def write_samples(out: Path, result) -> None:
    for split, samples in result.samples.items():
        write_jsonl_atomic(out / samples_file(split), (vars(s) for s in samples))


def split_and_sample(out: Path, pairs: list[dict], split: SplitConfig, samples: SampleConfig, seed: int):
    """The splits and their samples (``make_splits``) of the assembled pairs, written to samples/."""
    iou = np.load(out / REGIONS["iou"].file, mmap_mode="r")
    boxes = np.load(out / REGIONS["boxes"].file, mmap_mode="r")
    result = make_splits(pair_candidates(pairs, iou, boxes, samples.negative_iou), split, samples, seed)
    write_samples(out, result)
    return result


def ground_truth_found(iou: np.ndarray, pairs: Sequence[dict], positive_iou: float) -> list[dict[str, bool]]:
    """Per pair and frame: has its ground-truth box a region at IoU >= positive_iou (``report`` counts it by type)."""
    threshold = float(positive_iou)
    found = []
    for line in pairs:
        hits = {}
        for frame in ("target", "destination"):
            start, stop = line[f"{frame}_regions"]
            hits[frame] = bool(stop > start and iou[start:stop].max() >= threshold)
        found.append(hits)
    return found


def recall(out: Path, pairs: list[dict], positive_iou: float) -> dict:
    """Share of pairs whose ground truth has a region at IoU >= positive_iou, per frame: it bounds the samples."""
    found = ground_truth_found(np.load(out / REGIONS["iou"].file, mmap_mode="r"), pairs, positive_iou)
    return {
        frame: (sum(hits[frame] for hits in found) / len(pairs) if pairs else 0.0)
        for frame in ("target", "destination")
    }


def source_fingerprint(scans: Sequence[EpisodeScan]) -> str:
    """sha256 over the sorted (episode id, traj_data.json sha256) of every episode the build looked at."""
    digest = hashlib.sha256()
    for scan in sorted(scans, key=lambda s: s.episode_id):
        digest.update(f"{scan.episode_id}\t{scan.traj_sha256 or '-'}\n".encode())
    return digest.hexdigest()


def write_manifest(
    out: Path, recipe: BuildRecipe, limit: int | None, key: dict, source: dict, result, recall: dict, detector: dict
) -> None:
    """manifest.json, written last: its presence marks a finished build; its recipe is the build key's (the tree
    serialised)."""
    manifest = {
        "name": recipe.name,
        "version": recipe.version,
        "format_version": FORMAT_VERSION,
        "created_by": f"alfredfc {alfredfc.__version__}",
        "recipe": key["recipe"],
        "seed": recipe.seed,
        "limit": limit,
        "source": source,
        "detector": detector,
        "features_dtype": recipe.output.features_dtype,
        "counts": result.counts,
        "shortfalls": result.shortfalls,
        "recall_at_positive_iou": recall,
        "build_key": key,
        "environment": build_environment(str(detector["device"])),
        "files": file_checksums(out, output_files(out)),
    }
    write_json_atomic(out / MANIFEST, manifest)
