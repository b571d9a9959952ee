"""``alfredfc build``: an ALFRED root in, the ALFRED-fc dataset out.

Stages: scan (reader) -> extract (frames + mask, ``stages.extract``) -> detect + label (``stages.regions``) ->
assemble, split + samples, manifest (``stages.assemble``). The heavy part (extract, detect, label) runs over fixed
chunks of pairs; each finished chunk is saved in the chunk store (``stages.chunks``, under ``OUT/.work/``) so an
interrupted build, rerun with the same arguments, skips it. Chunks are the same on every run (the pair list is
sorted and the chunk size fixed), so a resumed build is byte-identical to an uninterrupted one. The final files
are assembled from the chunks, and ``manifest.json`` is written last: its presence marks a finished build.

Reliability: a bad episode is a line in ``rejects.jsonl``, never a crash; every file appears under its final name
only whole (temporary name, then rename), and a resumed build first removes the temporaries a killed one left; a
failed write (a full disk) stops the build with a BuildError naming the file, and the rerun resumes
(``stages.outdir``). ``workers`` decodes and masks the frames of a chunk in threads; results are taken in input
order, so they never change the output.

Scale-out: a request with a ``Shard`` runs only its chunks (chunk i belongs to shard i % count) and writes the
chunk store's shard marker instead of the final files; ``alfredfc.stages.shard.merge_shards`` gathers the shards'
chunks and runs the same ``finish_build``.
"""

from __future__ import annotations

import shutil
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from alfredfc.alfred.walk import walk_episodes
from alfredfc.dataset.format import FORMAT_VERSION, PAIRS, REJECTS, read_manifest
from alfredfc.dataset.io import read_jsonl, write_jsonl_atomic
from alfredfc.errors import BuildError, RecipeError
from alfredfc.recipe import recipe_dict
from alfredfc.recipe.build import BuildRecipe
from alfredfc.region_sources import REGION_SOURCES
from alfredfc.stages import assemble
from alfredfc.stages.chunks import ChunkStore, partition
from alfredfc.stages.mask_summary import confidence_summary
from alfredfc.stages.outdir import claimed, finished_build_matches, prepare_out, space_reported
from alfredfc.stages.regions import make_chunk
from alfredfc.stages.rejects import (
    BEYOND_LIMIT,
    check_strict,
    coverage_problems,
    reject_line,
    reject_order,
    sample_rejects,
)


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
    recipe: BuildRecipe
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


def build(request: BuildRequest) -> BuildSummary | ShardSummary:
    """Build (or resume, or find finished) the dataset of ``request``, or only its shard's chunks."""
    with claimed(Path(request.out), Path(request.alfred_root)):
        return _build(request)


def _build(request: BuildRequest) -> BuildSummary | ShardSummary:
    recipe = request.recipe
    out = request.out
    seconds: dict[str, float] = {}
    key = build_key(request)
    shard = request.shard
    if shard is None and finished_build_matches(out, key):
        return summary_from_manifest(out)
    prepare_out(out, key if shard is None else {**key, "shard": [shard.index, shard.count]}, request.force)

    started = time.perf_counter()
    scans = list(
        walk_episodes(
            request.alfred_root,
            recipe.source.alfred_splits,
            recipe.source.task_types,
            check_frames=True,
            follow_external_symlinks=request.follow_symlinks,
        )
    )
    seconds["scan"] = time.perf_counter() - started
    rejects = [reject_line(s, "scan", s.status, s.message) for s in scans if s.status != "ok"]
    check_strict(request.strict, rejects)
    usable = [s for s in scans if s.status == "ok"]
    if request.limit is not None:
        rejects += [
            reject_line(s, "scan", BEYOND_LIMIT, f"{s.traj_path}: usable, past --limit {request.limit}")
            for s in usable[request.limit :]
        ]
        usable = usable[: request.limit]
    if not usable:
        raise BuildError(
            f"{request.alfred_root}: no usable episode ({len(scans)} found, all rejected: "
            f"{dict(Counter(r['reason'] for r in rejects))})"
        )

    chunks = partition(usable)
    source = {
        "alfred_root": key["alfred_root"],
        "episodes": len(scans),
        "fingerprint": assemble.source_fingerprint(scans),
    }
    store = ChunkStore.of(out)
    episodes = {index: len(chunks[index]) for index in _owned(len(chunks), shard)}
    with space_reported(out, lambda: store.space_needed(episodes, recipe.detector.max_regions, final=shard is None)):
        return _chunks_and_finish(request, key, chunks, source, rejects, seconds, usable)


def _owned(n_chunks: int, shard: Shard | None) -> list[int]:
    """The chunks this process makes: all, or its shard's."""
    return [i for i in range(n_chunks) if shard is None or shard.owns(i)]


def _chunks_and_finish(
    request: BuildRequest, key: dict, chunks: list, source: dict, rejects: list[dict], seconds: dict, usable: list
) -> BuildSummary | ShardSummary:
    """The chunks not done yet (extract, detect, label), then the shard marker or the final files."""
    recipe, shard, store = request.recipe, request.shard, ChunkStore.of(request.out)
    owned = _owned(len(chunks), shard)
    todo = [i for i in owned if not store.done(i)]
    started = time.perf_counter()
    detector = None
    if todo or not store.has_detector():
        detector = REGION_SOURCES[recipe.regions.source].load(recipe.detector, usable, store.work / "detector")
    seconds["load detector"] = time.perf_counter() - started
    if detector is not None:
        description = detector.describe()
        if recipe.mask.source == "detector" and not detector.has_mask_head:
            raise RecipeError(
                "mask.source = 'detector' needs a Mask R-CNN weights file (--detector-weights: MOCA's, E.T.'s, "
                f"ALFWorld's, FILM's); the detector loaded has no mask head ({description['weights_source']})"
            )
        store.write_detector(description)
    for stage in ("extract", "detect"):
        seconds[stage] = 0.0
    with ThreadPoolExecutor(max_workers=max(1, request.workers)) as pool:
        for index in tqdm(todo, desc="extract+detect", unit="chunk", disable=not request.progress):
            make_chunk(store, index, chunks[index], detector, recipe.mask, recipe.regions, seconds, pool)
    if shard is not None:
        store.write_marker(
            {
                "build_key": key,
                "shard": [shard.index, shard.count],
                "chunks": len(chunks),
                "source": source,
                "scan_rejects": rejects,
                "files": store.signatures(owned),
            }
        )
        return ShardSummary(request.out, shard, len(owned), len(chunks), seconds, len(owned) - len(todo))
    return finish_build(request, key, len(chunks), source, rejects, seconds, len(chunks) - len(todo))


def finish_build(
    request: BuildRequest,
    key: dict,
    n_chunks: int,
    source: dict,
    rejects: list[dict],
    seconds: dict,
    resumed_chunks: int,
) -> BuildSummary:
    """The final files from the finished chunks in OUT/.work, the manifest last; then .work goes."""
    out, recipe, store = request.out, request.recipe, ChunkStore.of(request.out)
    rejects = list(rejects)
    started = time.perf_counter()
    pairs, chunk_rejects = assemble.assemble(out, store, range(n_chunks), recipe.output, request.progress)
    rejects.extend(chunk_rejects)
    check_strict(request.strict, rejects)
    seconds["assemble"] = time.perf_counter() - started

    started = time.perf_counter()
    result = assemble.split_and_sample(out, pairs, recipe.split, recipe.samples, recipe.seed)
    rejects.extend(sample_rejects(pairs, result))
    seconds["split+samples"] = time.perf_counter() - started

    rejects.sort(key=reject_order)
    missed = coverage_problems(source["episodes"], pairs, rejects)
    if missed:
        raise BuildError(f"{out}: internal error, refusing to finish a build that would hide an episode: {missed[0]}")
    write_jsonl_atomic(out / REJECTS, rejects)
    recall = assemble.recall(out, pairs, recipe.samples.positive_iou)
    check_strict(request.strict, rejects)
    assemble.write_manifest(out, recipe, request.limit, key, source, result, recall, store.detector())
    shutil.rmtree(store.work)
    return BuildSummary(
        out,
        len(pairs),
        Counter(r["reason"] for r in rejects),
        result.counts,
        result.shortfalls,
        recall,
        seconds,
        resumed_chunks,
        confidence_summary(pairs),
    )


def build_key(request: BuildRequest) -> dict:
    """What makes two builds the same build: the recipe, the root, the limit and whether links are followed."""
    return {
        "recipe": recipe_dict(request.recipe),
        "alfred_root": str(Path(request.alfred_root).resolve()),
        "limit": request.limit,
        "follow_symlinks": request.follow_symlinks,
        "format_version": FORMAT_VERSION,
    }


def summary_from_manifest(out: Path) -> BuildSummary:
    manifest = read_manifest(out)
    rejects = Counter(r["reason"] for r in read_jsonl(out / REJECTS))
    pairs = read_jsonl(out / PAIRS)
    return BuildSummary(
        out,
        len(pairs),
        rejects,
        manifest["counts"],
        manifest["shortfalls"],
        manifest["recall_at_positive_iou"],
        masks=confidence_summary(pairs),
    )
