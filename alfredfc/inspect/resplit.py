"""``alfredfc split``: new train/val/test splits of a finished output without re-running detection.

It rebuilds the exact ``PairCandidates`` the build gave ``make_splits`` (pairs.jsonl instructions, region rows and
regions/iou.npy) and re-runs ``make_splits`` with the manifest's recipe, a new seed and optionally new sizes or
grouping. The previous split is kept: its sample files and manifest move to ``history/<n>/`` (n = 1, 2, ...), which
the new manifest's checksums cover, so every earlier split stays reproducible and verifiable.
"""

from __future__ import annotations

import copy
from dataclasses import asdict
from pathlib import Path

import numpy as np

from alfredfc.build.samples import PairCandidates, SampleConfig
from alfredfc.build.split import SplitConfig, SplitResult, make_splits
from alfredfc.build.write import file_checksums, write_bytes_atomic, write_json_atomic, write_jsonl_atomic
from alfredfc.inspect.contents import SPLITS, Contents, load_contents, load_region_array, samples_path

HISTORY_DIR = "history"


def stored_candidates(contents: Contents) -> list[PairCandidates]:
    """The sampling view of every stored pair, from pairs.jsonl and regions/iou.npy."""
    iou = np.asarray(load_region_array(contents.root, "iou"))
    candidates = []
    for pair in contents.pairs:
        (t_start, t_stop), (d_start, d_stop) = pair["target_regions"], pair["destination_regions"]
        candidates.append(PairCandidates(
            pair_index=pair["pair_index"],
            episode=pair["episode"],
            alfred_split=pair["alfred_split"],
            scene=pair["scene"],
            object_type=pair["object_type"],
            receptacle_type=pair["receptacle_type"],
            instructions=tuple((i["repeat_idx"], i["text"]) for i in pair["instructions"]),
            target_rows=np.arange(t_start, t_stop),
            target_ious=iou[t_start:t_stop],
            destination_rows=np.arange(d_start, d_stop),
            destination_ious=iou[d_start:d_stop],
        ))
    return candidates


def split_recipe(recipe: dict, sizes: tuple[int, int, int] | None, group_by: str | None) -> dict:
    """The recipe with the ``[split]`` table's sizes and group_by replaced where given."""
    recipe = copy.deepcopy(recipe)
    section = recipe.setdefault("split", {})
    if sizes is not None:
        section["sizes"] = dict(zip(SPLITS, sizes))
    if group_by is not None:
        section["group_by"] = group_by
    return recipe


def _archive_previous(out: Path) -> Path:
    """Copy the current sample files and manifest to the next free ``history/<n>/``."""
    history = out / HISTORY_DIR
    taken = [int(p.name) for p in history.iterdir() if p.name.isdigit()] if history.is_dir() else []
    target = history / str(max(taken, default=0) + 1)
    for relative in ["manifest.json"] + [samples_path(Path(""), split).as_posix() for split in SPLITS]:
        write_bytes_atomic(target / relative, (out / relative).read_bytes())
    return target


def resplit(out: Path, seed: int, sizes: tuple[int, int, int] | None = None,
            group_by: str | None = None) -> tuple[SplitResult, Path]:
    """Re-split ``out`` in place; returns the new split and the folder the previous one was moved to."""
    out = Path(out)
    contents = load_contents(out)
    recipe = split_recipe(contents.manifest.get("recipe", {}), sizes, group_by)
    result = make_splits(stored_candidates(contents), SplitConfig.from_recipe(recipe["split"]),
                         SampleConfig.from_recipe(recipe.get("samples", {})), seed)
    previous = _archive_previous(out)
    for split in SPLITS:
        write_jsonl_atomic(samples_path(out, split), (asdict(sample) for sample in result.samples[split]))
    manifest = dict(contents.manifest, seed=seed, recipe=recipe, counts=result.counts,
                    shortfalls=result.shortfalls)
    manifest["files"] = file_checksums(out)
    write_json_atomic(out / "manifest.json", manifest)
    return result, previous
