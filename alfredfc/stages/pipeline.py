"""``alfredfc build``: an ALFRED root in, the ALFRED-fc dataset out.

Stages: scan (reader) -> extract (frames + mask) -> detect -> label -> split + samples -> write. The heavy part
(extract, detect, label) runs over fixed chunks of pairs; each finished chunk is saved under ``OUT/.work/`` so an
interrupted build, rerun with the same arguments, skips it. Chunks are the same on every run (the pair list is
sorted and the chunk size fixed), so a resumed build is byte-identical to an uninterrupted one. The final files
are assembled from the chunks, streamed into memory-mapped arrays, and ``manifest.json`` is written last: its
presence marks a finished build.

Reliability: a bad episode is a line in ``rejects.jsonl``, never a crash; every file appears under its final name
only whole (temporary name, then rename), and a resumed build first removes the temporaries a killed one left; a
failed write (a full disk) stops the build with a BuildError naming the file, and the rerun resumes. ``workers``
decodes and masks the frames of a chunk in threads; results are taken in input order, so they never change the
output.

Scale-out: a request with a ``Shard`` runs only its chunks (chunk i belongs to shard i % count; chunk boundaries are
global, so its chunk files are the one-process build's) and writes ``.work/shard.json`` instead of the final files;
``alfredfc.stages.shard.merge_shards`` gathers the shards' chunks and runs the same ``finish_build``.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import io
import json
import os
import shutil
import time
import zipfile
from collections import Counter
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

import alfredfc
from alfredfc.alfred.frames import frame_path
from alfredfc.alfred.records import EpisodeError, PickPlacePair
from alfredfc.alfred.walk import EpisodeScan, walk_episodes
from alfredfc.stages import oracle
from alfredfc.boxes import box_iou
from alfredfc.stages.mask import confidence_summary, load_mask_inputs, mask_placed_object
from alfredfc.stages.samples import PairCandidates, SampleConfig
from alfredfc.stages.split import SplitConfig, make_splits
from alfredfc.dataset.io import (
    file_checksums, read_jsonl, read_manifest, to_json, write_bytes_atomic, write_json_atomic, write_jsonl_atomic,
)
from alfredfc.environment import build_environment

FORMAT_VERSION = 2  # 2: pairs.jsonl has mask_confidence and mask_uncertain
CHUNK_PAIRS = 16  # pairs per resumable unit of work
WORK = ".work"
SHARD_MARKER = "shard.json"  # under OUT/.work of a shard build: written when all of its chunks are done
OUTPUT_ENTRIES = ("manifest.json", "pairs.jsonl", "rejects.jsonl", "samples", "regions", "images", WORK)
REGION_ARRAYS = ("features", "boxes", "geometry", "scores", "classes", "pair_index", "frame", "iou")
TARGET_FRAME, DESTINATION_FRAME = 0, 1
BEYOND_LIMIT = "beyond_limit"  # the reject reason of usable episodes left out by --limit (not a fault: --strict passes)
PAIR_STAGES = ("scan", "extract", "mask")  # rejects of these stages never became pairs ('samples' ones are)
UNCERTAIN_POLICIES = ("reject", "keep")  # mask.uncertain: what happens to an estimated mask below min_confidence


class MaskUncertain(EpisodeError):
    """An estimated mask below ``mask.min_confidence``: the pair is rejected at stage 'mask' with its score."""

    def __init__(self, confidence: float, message: str):
        super().__init__("mask_uncertain", message)
        self.confidence = confidence


class BuildError(RuntimeError):
    """The build cannot start or go on (bad arguments, a foreign output folder, --strict with rejects)."""


@dataclass(frozen=True)
class Shard:
    """Shard ``index`` of ``count``: the chunks i with i % count == index."""

    index: int
    count: int

    def __post_init__(self):
        if self.count < 1 or not 0 <= self.index < self.count:
            raise BuildError(f"shard index {self.index} of {self.count}: need 0 <= index < count")

    def owns(self, chunk: int) -> bool:
        return chunk % self.count == self.index


@dataclass(frozen=True)
class BuildRequest:
    alfred_root: Path
    out: Path
    recipe: dict
    limit: int | None = None
    force: bool = False
    strict: bool = False
    progress: bool = True
    workers: int = 1  # threads of the extract stage; never changes the output
    follow_symlinks: bool = False  # read episodes through links that leave the ALFRED root
    shard: Shard | None = None  # run only this shard's chunks; the final files come from merge_shards

    def __post_init__(self):
        if self.limit is not None and self.limit < 1:
            raise BuildError(f"--limit {self.limit}: must be at least 1 (leave it out to use every episode)")


@dataclass(frozen=True)
class BuildSummary:
    out: Path
    pairs: int
    rejects: Counter
    counts: dict
    shortfalls: dict
    recall: dict  # frame -> share of pairs with a region at IoU >= positive_iou
    seconds: dict = field(default_factory=dict)  # stage -> wall seconds in this run
    resumed_chunks: int = 0
    masks: dict = field(default_factory=dict)  # mask.confidence_summary of pairs.jsonl


@dataclass(frozen=True)
class ShardSummary:
    out: Path
    shard: Shard
    chunks: int  # chunks of this shard
    total_chunks: int  # chunks of the whole build
    seconds: dict
    resumed_chunks: int


@dataclass(frozen=True, eq=False)
class ExtractedPair:
    """One pair ready for detection: the target frame and the masked destination frame."""

    scan: EpisodeScan
    target: np.ndarray
    destination: np.ndarray
    mask_method: str
    mask_confidence: float
    oracle_boxes: tuple | None  # ((target boxes, classes), (destination boxes, classes)) for the oracle


def build(request: BuildRequest) -> BuildSummary | ShardSummary:
    """Build (or resume, or find finished) the dataset of ``request``, or only its shard's chunks."""
    with write_failures_as_build_errors(Path(request.out)), output_lock(Path(request.out)):
        return _build(request)


@contextmanager
def output_lock(out: Path):
    """One writer per output folder: an exclusive flock on the folder itself (no lock file to leave behind), which
    the OS drops when its holder dies, so a killed build never leaves it stuck; a second writer is refused."""
    if os.path.lexists(out) and not out.is_dir():
        raise BuildError(f"--out {out}: exists and is not a folder; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise BuildError(f"{out}: another alfredfc build or merge is writing into it; wait for it to end and "
                             "rerun (a killed one holds no lock)") from None
        yield
    finally:
        os.close(fd)


@contextmanager
def write_failures_as_build_errors(out: Path):
    """A failed write under OUT (or a full disk) becomes a BuildError that says the work is kept for a rerun."""
    try:
        yield
    except OSError as error:
        if not _is_output_failure(error, out):
            raise
        where = error.filename or out
        raise BuildError(f"{where}: cannot write ({error.strerror or error}); the finished work is kept in "
                         f"{out / WORK}: free disk space (or fix the cause) and rerun the same command "
                         "to resume") from error


def _check_mask_recipe(mask: dict) -> None:
    policy, threshold = mask["uncertain"], mask["min_confidence"]
    if policy not in UNCERTAIN_POLICIES:
        raise BuildError(f"mask.uncertain must be one of {UNCERTAIN_POLICIES}, got {policy!r}")
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not 0 <= threshold <= 1:
        raise BuildError(f"mask.min_confidence must be a number in [0, 1], got {threshold!r}")


def _is_output_failure(error: OSError, out: Path) -> bool:
    """A full disk or quota, or any failure on a file under OUT (not, say, a missing ALFRED root)."""
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    return bool(error.filename) and Path(os.path.realpath(error.filename)).is_relative_to(os.path.realpath(out))


def _build(request: BuildRequest) -> BuildSummary | ShardSummary:
    recipe = request.recipe
    out = request.out
    _check_mask_recipe(recipe["mask"])
    seconds: dict[str, float] = {}
    key = build_key(request)
    shard = request.shard
    if shard is None and finished_build_matches(out, key):
        return summary_from_manifest(out)
    prepare_out(out, key if shard is None else {**key, "shard": [shard.index, shard.count]}, request.force)

    started = time.perf_counter()
    scans = list(walk_episodes(request.alfred_root, tuple(recipe["source"]["alfred_splits"]),
                               tuple(recipe["source"]["task_types"]), check_frames=True,
                               follow_external_symlinks=request.follow_symlinks))
    seconds["scan"] = time.perf_counter() - started
    rejects = [_reject(s, "scan", s.status, s.message) for s in scans if s.status != "ok"]
    _check_strict(request, rejects)
    usable = [s for s in scans if s.status == "ok"]
    if request.limit is not None:
        rejects += [_reject(s, "scan", BEYOND_LIMIT, f"{s.traj_path}: usable, past --limit {request.limit}")
                    for s in usable[request.limit:]]
        usable = usable[: request.limit]
    if not usable:
        raise BuildError(f"{request.alfred_root}: no usable episode ({len(scans)} found, all rejected: "
                         f"{dict(Counter(r['reason'] for r in rejects))})")

    chunks = [usable[i:i + CHUNK_PAIRS] for i in range(0, len(usable), CHUNK_PAIRS)]
    source = {"alfred_root": key["alfred_root"], "episodes": len(scans), "fingerprint": source_fingerprint(scans)}
    work = out / WORK
    owned = [i for i in range(len(chunks)) if shard is None or shard.owns(i)]
    todo = [i for i in owned if not _chunk_done(work, i)]
    started = time.perf_counter()
    detector = _load_detector(recipe) if todo or not (work / "detector.json").is_file() else None
    seconds["load detector"] = time.perf_counter() - started
    if detector is not None:
        write_json_atomic(work / "detector.json", detector.describe())
    for stage in ("extract", "detect"):
        seconds[stage] = 0.0
    with ThreadPoolExecutor(max_workers=max(1, request.workers)) as pool:
        for index in tqdm(todo, desc="extract+detect", unit="chunk", disable=not request.progress):
            _run_chunk(work, index, chunks[index], detector, recipe, seconds, pool)
    if shard is not None:
        write_json_atomic(work / SHARD_MARKER, {"build_key": key, "shard": [shard.index, shard.count],
                                                "chunks": len(chunks), "source": source, "scan_rejects": rejects,
                                                "files": file_checksums(work, chunk_files(work, owned))})
        return ShardSummary(out, shard, len(owned), len(chunks), seconds, len(owned) - len(todo))
    return finish_build(request, key, len(chunks), source, rejects, seconds, len(chunks) - len(todo))


def finish_build(request: BuildRequest, key: dict, n_chunks: int, source: dict, rejects: list[dict],
                 seconds: dict, resumed_chunks: int) -> BuildSummary:
    """The final files from the finished chunks in OUT/.work, the manifest last; then .work goes."""
    out, recipe, work = request.out, request.recipe, request.out / WORK
    rejects = list(rejects)
    started = time.perf_counter()
    pairs, chunk_rejects = _assemble(out, n_chunks, recipe, request.progress)
    rejects.extend(chunk_rejects)
    _check_strict(request, rejects)
    seconds["assemble"] = time.perf_counter() - started

    started = time.perf_counter()
    result = _split_and_sample(out, pairs, recipe)
    rejects.extend(sample_rejects(pairs, result))
    seconds["split+samples"] = time.perf_counter() - started

    rejects.sort(key=lambda r: (r["episode"], r["stage"]))
    missed = coverage_problems(source["episodes"], pairs, rejects)
    if missed:
        raise BuildError(f"{out}: internal error, refusing to finish a build that would hide an episode: {missed[0]}")
    write_jsonl_atomic(out / "rejects.jsonl", rejects)
    recall = _recall(out, pairs, recipe)
    _check_strict(request, rejects)
    _write_manifest(out, request, key, source, result, recall, json.loads((work / "detector.json").read_text()))
    shutil.rmtree(work)
    return BuildSummary(out, len(pairs), Counter(r["reason"] for r in rejects), result.counts, result.shortfalls,
                        recall, seconds, resumed_chunks, confidence_summary(pairs))


# ---------------------------------------------------------------- output folder and resumption

def _check_strict(request: BuildRequest, rejects: list[dict]) -> None:
    """--strict: stop at the first stage that rejects an episode, before any more work is spent."""
    rejects = [r for r in rejects if r["reason"] != BEYOND_LIMIT]
    if request.strict and rejects:
        reasons = dict(sorted(Counter(r["reason"] for r in rejects).items()))
        first = min(rejects, key=lambda r: r["episode"])
        raise BuildError(f"--strict: {len(rejects)} episode(s) rejected ({reasons}); first: {first['episode']}: "
                         f"{first['reason']}: {first['message']}")


def build_key(request: BuildRequest) -> dict:
    """What makes two builds the same build: the recipe, the root, the limit and whether links are followed."""
    return {"recipe": request.recipe, "alfred_root": str(Path(request.alfred_root).resolve()),
            "limit": request.limit, "follow_symlinks": request.follow_symlinks, "format_version": FORMAT_VERSION}


def finished_build_matches(out: Path, key: dict) -> bool:
    """OUT holds a finished build of ``key``; leftover .work of a build killed while it cleaned up is removed."""
    try:
        manifest = read_manifest(out)
    except (FileNotFoundError, ValueError):  # none, or a broken one: not this finished build
        return False
    if manifest.get("build_key") != key:
        return False
    shutil.rmtree(out / WORK, ignore_errors=True)
    return True


def prepare_out(out: Path, key: dict, force: bool) -> None:
    """Refuse a non-empty folder that is not (a start of) this build, unless --force clears our entries from it."""
    out.mkdir(parents=True, exist_ok=True)
    state = out / WORK / "build.json"
    same = state.is_file() and _read_json_or_none(state) == key
    if not same and any(out.iterdir()):
        if not force:
            raise BuildError(f"{out}: not empty and not an unfinished build of this recipe and root; "
                             "choose another --out or pass --force to replace the alfredfc output in it")
        for entry in OUTPUT_ENTRIES:
            path = out / entry
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
    if same:
        _remove_temporaries(out)
    else:
        write_json_atomic(state, key)


def _read_json_or_none(path: Path):
    try:
        return json.loads(path.read_bytes())
    except ValueError:
        return None


def _remove_temporaries(out: Path) -> None:
    """The half-written files a killed build left (``*.tmp-<pid>``, ``regions/*.npy.tmp``): never part of OUT."""
    for path in sorted(out.rglob("*")):
        if path.is_file() and (".tmp-" in path.name or path.name.endswith(".npy.tmp")):
            path.unlink()


def _chunk_done(work: Path, index: int) -> bool:
    return (work / "chunks" / f"{index:06d}.json").is_file()


def chunk_files(work: Path, chunks: Sequence[int]) -> list[str]:
    """The files under ``work`` of the finished ``chunks``: arrays, metadata and destination images."""
    names = []
    for chunk in chunks:
        names += [f"chunks/{chunk:06d}.npz", f"chunks/{chunk:06d}.json"]
        names += sorted(p.relative_to(work).as_posix() for p in (work / "images").glob(f"{chunk:06d}-*")
                        if ".tmp-" not in p.name)
    return names


# ---------------------------------------------------------------- extract, detect, label (per chunk)

def _load_detector(recipe: dict):
    from alfredfc.detector.model import DetectorConfig, load_detector

    return load_detector(DetectorConfig.from_recipe(recipe["detector"]))


def _run_chunk(work: Path, index: int, scans: Sequence[EpisodeScan], detector, recipe: dict,
               seconds: dict, pool: ThreadPoolExecutor) -> None:
    started = time.perf_counter()
    extracted, metas = [], []
    for scan, result in zip(scans, pool.map(lambda s: _extract_or_reject(s, recipe, detector.class_names), scans)):
        if isinstance(result, ExtractedPair):
            extracted.append(result)
        else:
            metas.append({"reject": result})
    seconds["extract"] += time.perf_counter() - started

    started = time.perf_counter()
    frames = [image for pair in extracted for image in (pair.target, pair.destination)]
    if recipe["regions"]["source"] == "oracle":
        boxes = [b for pair in extracted for b, _ in pair.oracle_boxes]
        classes = [c for pair in extracted for _, c in pair.oracle_boxes]
        regions = detector.regions_for_boxes(frames, boxes, classes) if frames else []
    else:
        regions = detector.detect(frames) if frames else []
    seconds["detect"] += time.perf_counter() - started

    arrays = {name: [] for name in REGION_ARRAYS if name != "pair_index"}
    arrays["slot"] = []
    for slot, pair in enumerate(extracted):
        scan = pair.scan
        target_regions, destination_regions = regions[2 * slot], regions[2 * slot + 1]
        for frame, frame_regions, truth in ((TARGET_FRAME, target_regions, scan.pair.target_box),
                                            (DESTINATION_FRAME, destination_regions, scan.pair.destination_box)):
            n = len(frame_regions.boxes)
            arrays["features"].append(frame_regions.features)
            arrays["boxes"].append(frame_regions.boxes)
            arrays["geometry"].append(frame_regions.geometry)
            arrays["scores"].append(frame_regions.scores)
            arrays["classes"].append(frame_regions.classes)
            arrays["frame"].append(np.full(n, frame, np.uint8))
            arrays["iou"].append(box_iou(frame_regions.boxes, np.asarray([truth], np.float32))[:, 0]
                                 .astype(np.float32))
            arrays["slot"].append(np.full(n, slot, np.int32))
        png = _encode_png(pair.destination)
        write_bytes_atomic(work / "images" / f"{index:06d}-{slot:02d}-destination.png", png)
        metas.append(_pair_meta(scan, pair, len(target_regions.boxes), len(destination_regions.boxes), slot,
                                float(recipe["mask"]["min_confidence"])))
    shapes = {"features": (0, 1024), "boxes": (0, 4), "geometry": (0, 7)}
    stacked = {name: (np.concatenate(parts) if parts else np.zeros(shapes.get(name, (0,)), np.float32))
               for name, parts in arrays.items()}
    buffer = io.BytesIO()
    np.savez(buffer, **stacked)
    write_bytes_atomic(work / "chunks" / f"{index:06d}.npz", buffer.getvalue())
    write_bytes_atomic(work / "chunks" / f"{index:06d}.json", (to_json(metas) + "\n").encode("utf-8"))


def _extract_or_reject(scan: EpisodeScan, recipe: dict, class_names: Sequence[str]) -> ExtractedPair | dict:
    """The extracted pair, or the reject line of an episode whose frames or masks cannot be used."""
    try:
        return extract_pair(scan, recipe, class_names)
    except MaskUncertain as error:
        return {**_reject(scan, "mask", "mask_uncertain", error.message), "mask_confidence": error.confidence}
    except EpisodeError as error:
        return _reject(scan, "extract", error.reason, error.message)
    except (cv2.error, ValueError) as error:  # frames or masks that decode but cannot be combined
        return _reject(scan, "extract", "extract_failed", f"{scan.traj_path.parent}: {type(error).__name__}: "
                       f"{str(error).strip()}")
    except OSError as error:  # a read the checks of alfred.files did not foresee: this episode's fault only
        return _reject(scan, "extract", "unreadable", f"{error.filename or scan.traj_path.parent}: "
                       f"{error.strerror or error}")


def extract_pair(scan: EpisodeScan, recipe: dict, class_names: Sequence[str]) -> ExtractedPair:
    """Frames of the pair, the after-place frame with the placed object masked, and oracle boxes when asked."""
    pair: PickPlacePair = scan.pair
    inputs = load_mask_inputs(pair)
    masked = mask_placed_object(inputs, fill=recipe["mask"]["fill"])
    min_confidence = float(recipe["mask"]["min_confidence"])
    if masked.confidence < min_confidence and recipe["mask"]["uncertain"] == "reject":
        raise MaskUncertain(masked.confidence, f"{inputs.source}: estimated mask confidence "
                            f"{masked.confidence:.3f} < mask.min_confidence {min_confidence}")
    oracle_boxes = None
    if recipe["regions"]["source"] == "oracle":
        oracle_boxes = oracle.oracle_boxes(pair, inputs.replay, inputs.instance_mask, masked.object_mask,
                                           class_names, int(recipe["regions"]["oracle_min_area"]))
    return ExtractedPair(scan, inputs.pickup_first, masked.image, masked.method, round(masked.confidence, 4),
                         oracle_boxes)



def _encode_png(image_rgb: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("cv2 could not encode a PNG")
    return data.tobytes()


def _pair_meta(scan: EpisodeScan, extracted: ExtractedPair, n_target: int, n_destination: int, slot: int,
               min_confidence: float) -> dict:
    pair = scan.pair
    return {
        "slot": slot,
        "episode": scan.episode_id,
        "alfred_split": scan.alfred_split,
        "scene": pair.episode.scene,
        "object_type": pair.object_type,
        "receptacle_type": pair.receptacle_type,
        "target_image": pair.target_image,
        "destination_image": pair.destination_image,
        "target_source": str(frame_path(pair.episode, pair.target_image_index)),
        "target_box": [float(v) for v in pair.target_box],
        "destination_box": [float(v) for v in pair.destination_box],
        "mask_method": extracted.mask_method,
        "mask_confidence": extracted.mask_confidence,
        "mask_uncertain": extracted.mask_confidence < min_confidence,  # kept only with mask.uncertain = "keep"
        "instructions": [{"repeat_idx": a.repeat_idx, "text": a.task_desc} for a in pair.episode.annotations],
        "n_target_regions": n_target,
        "n_destination_regions": n_destination,
    }


def _reject(scan: EpisodeScan, stage: str, reason: str, message: str) -> dict:
    return {"episode": scan.episode_id, "alfred_split": scan.alfred_split, "stage": stage, "reason": reason,
            "message": message}


# ---------------------------------------------------------------- assemble the final files

def _chunk_metas(work: Path, n_chunks: int) -> Iterator[tuple[int, list[dict]]]:
    for index in range(n_chunks):
        path = work / "chunks" / f"{index:06d}.json"
        try:
            yield index, json.loads(path.read_text(encoding="utf-8"))
        except ValueError as error:  # JSON or UTF-8
            raise _corrupt_chunk(path, error) from None


def _load_chunk(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as chunk:
            return {name: chunk[name] for name in chunk.files}
    except (ValueError, EOFError, KeyError, zipfile.BadZipFile) as error:
        raise _corrupt_chunk(path, error) from None


def _corrupt_chunk(path: Path, error: Exception) -> BuildError:
    return BuildError(f"{path}: corrupt chunk ({type(error).__name__}: {error}); delete "
                      f"{path.with_suffix('.json')} and rerun to rebuild it")


def _assemble(out: Path, n_chunks: int, recipe: dict, progress: bool) -> tuple[list[dict], list[dict]]:
    """pairs.jsonl, images/ and regions/*.npy from the chunks, streaming one chunk at a time."""
    work = out / WORK
    pairs, rejects = [], []
    for index, metas in _chunk_metas(work, n_chunks):
        for meta in metas:
            if "reject" in meta:
                rejects.append(meta["reject"])
            else:
                pairs.append({**meta, "chunk": index})
    total = sum(p["n_target_regions"] + p["n_destination_regions"] for p in pairs)
    features_dtype = np.dtype(recipe["output"]["features_dtype"])
    layout = {"features": (features_dtype, (total, 1024)), "boxes": (np.float32, (total, 4)),
              "geometry": (np.float32, (total, 7)), "scores": (np.float32, (total,)),
              "classes": (np.int64, (total,)), "pair_index": (np.int32, (total,)),
              "frame": (np.uint8, (total,)), "iou": (np.float32, (total,))}
    regions_dir = out / "regions"
    regions_dir.mkdir(parents=True, exist_ok=True)
    maps = {name: _open_region_array(regions_dir / f"{name}.npy.tmp", dtype, shape)
            for name, (dtype, shape) in layout.items()}

    row = 0
    by_chunk: dict[int, list[tuple[int, dict]]] = {}
    for pair_index, pair in enumerate(pairs):
        by_chunk.setdefault(pair["chunk"], []).append((pair_index, pair))
    lines = []
    for index in tqdm(sorted(by_chunk), desc="assemble", unit="chunk", disable=not progress):
        arrays = _load_chunk(work / "chunks" / f"{index:06d}.npz")
        for pair_index, pair in by_chunk[index]:
            selected = arrays["slot"] == pair["slot"]
            n = int(selected.sum())
            for name in REGION_ARRAYS:
                if name == "pair_index":
                    maps[name][row:row + n] = pair_index
                else:
                    maps[name][row:row + n] = arrays[name][selected].astype(layout[name][0], copy=False)
            n_target = pair["n_target_regions"]
            images = _write_pair_images(out, work, index, pair, pair_index)
            lines.append(_pair_line(pair, pair_index, row, n_target, n, images))
            row += n
    for name, array in maps.items():
        array.flush()
        del array
    maps.clear()
    for name in layout:
        (regions_dir / f"{name}.npy.tmp").replace(regions_dir / f"{name}.npy")
    write_jsonl_atomic(out / "pairs.jsonl", lines)
    return lines, rejects


def _open_region_array(path: Path, dtype, shape: tuple) -> np.memmap:
    """A writable .npy memmap whose blocks are allocated up front: a full disk is then an OSError here, not a
    SIGBUS later when a page of the map is written."""
    array = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)
    with open(path, "r+b") as f:
        try:
            os.posix_fallocate(f.fileno(), 0, os.fstat(f.fileno()).st_size)
        except OSError as error:
            raise OSError(error.errno, error.strerror, str(path)) from error
    return array


def _write_pair_images(out: Path, work: Path, chunk: int, pair: dict, pair_index: int) -> dict:
    source = Path(pair["target_source"])
    target_name = f"images/{pair_index:06d}-target{source.suffix.lower()}"
    destination_name = f"images/{pair_index:06d}-destination.png"
    write_bytes_atomic(out / target_name, source.read_bytes())
    write_bytes_atomic(out / destination_name,
                       (work / "images" / f"{chunk:06d}-{pair['slot']:02d}-destination.png").read_bytes())
    return {"target": target_name, "destination": destination_name}


def _pair_line(pair: dict, pair_index: int, row: int, n_target: int, n: int, images: dict) -> dict:
    keep = ("episode", "alfred_split", "scene", "object_type", "receptacle_type", "target_image",
            "destination_image", "target_box", "destination_box", "mask_method", "mask_confidence", "mask_uncertain",
            "instructions")
    line = {name: pair[name] for name in keep}
    line.update(pair_index=pair_index, target_regions=[row, row + n_target],
                destination_regions=[row + n_target, row + n], images=images)
    return line


# ---------------------------------------------------------------- split, samples, rejects, manifest

def pair_candidates(pairs: Sequence[dict], iou: np.ndarray) -> list[PairCandidates]:
    """The sampling view of pairs.jsonl lines and regions/iou.npy (also used by ``alfredfc split``)."""
    candidates = []
    for line in pairs:
        t0, t1 = line["target_regions"]
        d0, d1 = line["destination_regions"]
        candidates.append(PairCandidates(
            pair_index=line["pair_index"], episode=line["episode"], alfred_split=line["alfred_split"],
            scene=line["scene"], object_type=line["object_type"], receptacle_type=line["receptacle_type"],
            instructions=tuple((i["repeat_idx"], i["text"]) for i in line["instructions"]),
            target_rows=np.arange(t0, t1), target_ious=np.asarray(iou[t0:t1], np.float64),
            destination_rows=np.arange(d0, d1), destination_ious=np.asarray(iou[d0:d1], np.float64),
        ))
    return candidates


def write_samples(out: Path, result) -> None:
    for split, samples in result.samples.items():
        write_jsonl_atomic(out / "samples" / f"{split}.jsonl", (vars(s) for s in samples))


def _split_and_sample(out: Path, pairs: list[dict], recipe: dict):
    iou = np.load(out / "regions" / "iou.npy", mmap_mode="r")
    result = make_splits(pair_candidates(pairs, iou), SplitConfig.from_recipe(recipe["split"]),
                         SampleConfig.from_recipe(recipe["samples"]), int(recipe["seed"]))
    write_samples(out, result)
    return result


def coverage_problems(episodes: int, pairs: Sequence[dict], rejects: Sequence[dict]) -> list[str]:
    """The invariant that nothing is lost or hidden: each of the ``episodes`` episode folders the scan found is in
    exactly one of pairs.jsonl and the scan/extract/mask lines of rejects.jsonl (a 'samples' reject is about a pair)."""
    ids = [p.get("episode") for p in pairs] + [r.get("episode") for r in rejects if r.get("stage") in PAIR_STAGES]
    problems = [f"episode {e} is {n} times in pairs.jsonl and the scan/extract rejects"
                for e, n in sorted(Counter(ids).items()) if n > 1]
    if len(set(ids)) != episodes:
        problems.append(f"pairs.jsonl and the scan/extract rejects hold {len(set(ids))} episodes, the scan found "
                        f"{episodes}")
    return problems


def sample_rejects(pairs: list[dict], result) -> list[dict]:
    """Pairs that made it through detection but are in no sample, with why."""
    used = {s.episode for samples in result.samples.values() for s in samples}
    rejects = []
    for line in pairs:
        episode = line["episode"]
        if episode in used:
            continue
        reason = "not_in_a_split" if episode in result.excluded else "no_samples"
        message = result.excluded.get(episode, "no positive target and destination regions, or trimmed to size")
        rejects.append({"episode": episode, "alfred_split": line["alfred_split"], "stage": "samples",
                        "reason": reason, "message": message})
    return rejects


def _recall(out: Path, pairs: list[dict], recipe: dict) -> dict:
    """Share of pairs whose ground truth has a region at IoU >= positive_iou, per frame: it bounds the samples."""
    iou = np.load(out / "regions" / "iou.npy", mmap_mode="r")
    threshold = float(recipe["samples"]["positive_iou"])
    hits = {"target": 0, "destination": 0}
    for line in pairs:
        for frame in hits:
            start, stop = line[f"{frame}_regions"]
            hits[frame] += bool(stop > start and iou[start:stop].max() >= threshold)
    return {frame: (count / len(pairs) if pairs else 0.0) for frame, count in hits.items()}


def source_fingerprint(scans: Sequence[EpisodeScan]) -> str:
    """sha256 over the sorted (episode id, traj_data.json sha256) of every episode the build looked at."""
    digest = hashlib.sha256()
    for scan in sorted(scans, key=lambda s: s.episode_id):
        digest.update(f"{scan.episode_id}\t{scan.traj_sha256 or '-'}\n".encode("utf-8"))
    return digest.hexdigest()


def _write_manifest(out: Path, request: BuildRequest, key: dict, source: dict, result, recall: dict,
                    detector: dict) -> None:
    relative = ["pairs.jsonl", "rejects.jsonl"]
    relative += [f"samples/{split}.jsonl" for split in result.samples]
    relative += [f"regions/{name}.npy" for name in REGION_ARRAYS]
    relative += sorted(p.relative_to(out).as_posix() for p in (out / "images").iterdir())
    manifest = {
        "name": request.recipe["name"],
        "version": request.recipe["version"],
        "format_version": FORMAT_VERSION,
        "created_by": f"alfredfc {alfredfc.__version__}",
        "recipe": request.recipe,
        "seed": request.recipe["seed"],
        "limit": request.limit,
        "source": source,
        "detector": detector,
        "features_dtype": request.recipe["output"]["features_dtype"],
        "counts": result.counts,
        "shortfalls": result.shortfalls,
        "recall_at_positive_iou": recall,
        "build_key": key,
        "environment": build_environment(str(detector["device"])),
        "files": file_checksums(out, relative),
    }
    write_json_atomic(out / "manifest.json", manifest)


def summary_from_manifest(out: Path) -> BuildSummary:
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    rejects = Counter(r["reason"] for r in read_jsonl(out / "rejects.jsonl"))
    pairs = read_jsonl(out / "pairs.jsonl")
    return BuildSummary(out, len(pairs), rejects, manifest["counts"], manifest["shortfalls"],
                        manifest["recall_at_positive_iou"], masks=confidence_summary(pairs))

