"""Scale-out of the build: merge shard builds into the one-process output, and run the shards under torchrun.

A shard build (``alfredfc build --num-shards N --shard-index I``) leaves its chunk files and ``.work/shard.json``
in its own folder. ``merge_shards`` checks that the shards are one build (same build key, shards 0..N-1 once
each, every chunk present), links their chunk files into OUT/.work and runs the build's own ``finish_build``: the
result is byte-identical to a one-process build. Under torchrun every rank builds shard RANK of WORLD_SIZE into
OUT/.work/shards/ (OUT on a filesystem all nodes see), and rank 0 merges.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from datetime import timedelta
from pathlib import Path

from alfredfc.dataset.format import WORK
from alfredfc.errors import BuildError
from alfredfc.recipe import DEVICES, parse_section
from alfredfc.recipe.build import BuildRecipe
from alfredfc.stages.chunks import ChunkStore
from alfredfc.stages.outdir import claimed, finished_build_matches, prepare_out, space_reported
from alfredfc.stages.pipeline import (
    BuildRequest,
    BuildSummary,
    Shard,
    ShardSummary,
    build,
    build_key,
    finish_build,
    summary_from_manifest,
)
from alfredfc.torchrun import torchrun_ranks

# detector.json entries that may differ between shards without changing their regions
RUN_ONLY_DETECTOR_KEYS = ("torch_threads",)
# the ranks wait at a barrier while the slowest shard detects: torch's default 30 minutes would end a large build
BARRIER_TIMEOUT = timedelta(days=7)


def merge_shards(
    out: Path,
    shard_dirs: Sequence[Path],
    force: bool = False,
    strict: bool = False,
    progress: bool = True,
    check: Callable[[Path, dict, BuildRecipe, Path], None] | None = None,
) -> BuildSummary:
    """The finished dataset in ``out`` from the finished shard builds in ``shard_dirs``; ``check(shard_dir, marker,
    recipe, out)`` runs on each shard once its signatures are checked, before anything is merged (``alfredfc
    merge`` passes validate's content checks, ``alfredfc.inspect.shard_check``)."""
    out = Path(out)
    shard_dirs = [Path(d) for d in shard_dirs]
    if any(out.resolve() == d.resolve() for d in shard_dirs):
        raise BuildError(f"{out}: is one of the shards; merge into another folder")
    markers = [ChunkStore.of(d).read_marker() for d in shard_dirs]
    key = _check_shards(shard_dirs, markers)
    recipe = parse_section(BuildRecipe, key["recipe"], f"{shard_dirs[0]}: the shard marker's recipe")
    for shard_dir, marker in zip(shard_dirs, markers):
        if check is not None:
            check(shard_dir, marker, recipe, out)
    request = BuildRequest(
        alfred_root=Path(key["alfred_root"]),
        out=out,
        recipe=recipe,
        limit=key["limit"],
        force=force,
        strict=strict,
        progress=progress,
        follow_symlinks=key["follow_symlinks"],
    )
    with claimed(out, request.alfred_root):
        if finished_build_matches(out, key):
            return summary_from_manifest(out)
        prepare_out(out, key, force)
        started = time.perf_counter()
        store = ChunkStore.of(out)
        by_index = sorted(zip(markers, shard_dirs), key=lambda m: m[0]["shard"][0])
        for marker, shard_dir in by_index:
            store.gather(ChunkStore.of(shard_dir), shard_chunks(marker))
        store.write_detector(_detector_description([d for _, d in by_index]))
        seconds = {"gather": time.perf_counter() - started}
        first = by_index[0][0]
        episodes = {index: len(entries) for index, entries in store.entries(range(first["chunks"]))}
        with space_reported(out, lambda: store.space_needed(episodes, recipe.detector.max_regions)):
            return finish_build(request, key, first["chunks"], first["source"], first["scan_rejects"], seconds, 0)


def shard_chunks(marker: dict) -> range:
    """The chunks a shard marker's shard owns."""
    index, count = marker["shard"]
    return range(index, marker["chunks"], count)


def _check_shards(shard_dirs: Sequence[Path], markers: Sequence[dict]) -> dict:
    """The common build key of the shards; a BuildError when they are not all the shards of one build."""
    key = markers[0]["build_key"]
    for shard_dir, marker in zip(shard_dirs, markers):
        if marker["build_key"] != key or marker["chunks"] != markers[0]["chunks"]:
            raise BuildError(
                f"{shard_dir}: a shard of another build than {shard_dirs[0]} (recipe, ALFRED root, "
                "limit or format differ)"
            )
        if marker["source"] != markers[0]["source"] or marker["scan_rejects"] != markers[0]["scan_rejects"]:
            raise BuildError(
                f"{shard_dir}: read other ALFRED files than {shard_dirs[0]} (the root changed between "
                "the shard builds; rebuild the shards from the same root)"
            )
    count = markers[0]["shard"][1]
    indices = sorted(m["shard"][0] for m in markers)
    if any(m["shard"][1] != count for m in markers) or indices != list(range(count)):
        found = ", ".join(f"{m['shard'][0]} of {m['shard'][1]}" for m in markers)
        raise BuildError(f"shards {found}: need each of shards 0..{count - 1} of {count} exactly once")
    for shard_dir, marker in zip(shard_dirs, markers):
        store = ChunkStore.of(shard_dir)
        missing = store.missing(shard_chunks(marker))
        if missing:
            raise BuildError(
                f"{shard_dir}: chunk {missing[0]} of shard {marker['shard'][0]} is missing; rerun "
                "that shard's build command"
            )
        store.check_signatures(marker["files"], shard_chunks(marker))
    return key


def _detector_description(shard_dirs: Sequence[Path]) -> dict:
    """Shard 0's detector.json (``shard_dirs`` in shard order); the others must match it but for run-only entries
    (thread counts)."""
    descriptions = [ChunkStore.of(d).detector() for d in shard_dirs]
    comparable = [{k: v for k, v in d.items() if k not in RUN_ONLY_DETECTOR_KEYS} for d in descriptions]
    for shard_dir, description in zip(shard_dirs, comparable):
        if description != comparable[0]:
            changed = sorted(
                k for k in description.keys() | comparable[0].keys() if description.get(k) != comparable[0].get(k)
            )
            raise BuildError(f"{shard_dir}: its detector differs from {shard_dirs[0]}'s in {changed}")
    return descriptions[0]


# ---------------------------------------------------------------- torchrun


def build_distributed(request: BuildRequest) -> BuildSummary | ShardSummary:
    """One shard per torchrun rank (on cuda:LOCAL_RANK when the recipe's device is cuda); rank 0 merges and returns
    the BuildSummary, the other ranks their ShardSummary."""
    import torch
    import torch.distributed as dist

    ranks = torchrun_ranks()
    if ranks is None:
        raise BuildError("--distributed: RANK and WORLD_SIZE are not set; start the build with torchrun")
    rank, world = ranks.rank, ranks.world
    device = request.recipe.detector.device
    if device not in DEVICES:
        raise BuildError(f"--distributed: detector device {device!r}; use cpu or cuda (rank r takes cuda:LOCAL_RANK)")
    if device == "cuda":
        torch.cuda.set_device(ranks.local_rank)  # "cuda" now means this rank's GPU, and detector.json still says "cuda"
    out = Path(request.out)
    dist.init_process_group("gloo", timeout=BARRIER_TIMEOUT)  # only barriers pass between ranks: no GPU needed
    try:
        if finished_build_matches(out, build_key(request)):
            return summary_from_manifest(out)
        if rank == 0:
            with claimed(out, Path(request.alfred_root)):
                prepare_out(out, build_key(request), request.force)
        dist.barrier()
        shard_dirs = [out / WORK / "shards" / f"{r:05d}-of-{world:05d}" for r in range(world)]
        shard_summary = build(
            dataclasses.replace(
                request,
                out=shard_dirs[rank],
                shard=Shard(rank, world),
                force=False,
                progress=request.progress and rank == 0,
            )
        )
        dist.barrier()
        merged = merge_shards(out, shard_dirs, strict=request.strict, progress=request.progress) if rank == 0 else None
        dist.barrier()  # every rank leaves gloo together: one leaving early aborts its process
        return merged if rank == 0 else shard_summary
    finally:
        dist.destroy_process_group()
