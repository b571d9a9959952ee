"""``alfredfc stats``: the paper's dataset table and per-split composition, recomputed from the output files.

Everything is counted from pairs.jsonl, samples/*.jsonl and regions/iou.npy, never taken from the manifest's own
``counts``, so the figures double as a check of the manifest (``validate`` compares the two).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from alfredfc.alfred.manifest import task_type_of
from alfredfc.alfred.types import TASK_TYPES, TRAIN_VALID_SPLITS
from alfredfc.dataset.format import FRAMES, SPLITS, Contents, load_contents, load_region_array
from alfredfc.dataset.kinds import NEGATIVE_KINDS, POSITIVE_KIND, SAMPLE_KINDS
from alfredfc.inspect.coverage import Coverage, coverage, format_coverage, scan_pair_types
from alfredfc.inspect.text import TextStats, text_stats
from alfredfc.recipe.build import feature_description
from alfredfc.recipe.published import COCO_CLASSES
from alfredfc.stages.mask_summary import confidence_summary, format_confidence_summary

IOU_BIN_EDGES = tuple(round(0.1 * k, 1) for k in range(11))


@dataclass(frozen=True)
class SplitStats:
    split: str
    samples: int
    kinds: dict[str, int]  # negative_kind -> samples ("none" are the positives)
    image_pairs: int
    object_types: dict[str, int]  # over the split's image pairs
    receptacle_types: dict[str, int]
    mask_methods: dict[str, int]
    masks: dict  # mask.confidence_summary of the split's pairs
    regions_per_image: dict[str, dict[int, int]]  # frame -> {number of regions: images}
    iou_histograms: dict[str, list[int]]  # frame -> candidates per IOU_BIN_EDGES bin


@dataclass(frozen=True)
class DatasetStats:
    text: TextStats
    task_types: dict[str, TextStats]  # the text table per ALFRED task type (ALFRED-fc+ has six)
    samples_per_split: dict[str, int]
    splits: tuple[SplitStats, ...]
    pairs_without_samples: int
    shortfalls: object  # as the manifest records them
    masks: dict  # mask.confidence_summary of every pair
    mask_rejects: int  # rejects.jsonl lines with reason mask_uncertain
    region_features: str  # regions.features of the build's recipe (recipe.build.feature_description)


def _sorted_counts(values) -> dict:
    return dict(sorted(Counter(values).items(), key=lambda item: (-item[1], str(item[0]))))


def _split_stats(split: str, samples: tuple[dict, ...], pairs: list[dict], iou: np.ndarray) -> SplitStats:
    kinds = Counter(row["negative_kind"] for row in samples)
    regions_per_image, histograms = {}, {}
    for frame in FRAMES:
        ranges = [pair[f"{frame}_regions"] for pair in pairs]
        regions_per_image[frame] = dict(sorted(Counter(stop - start for start, stop in ranges).items()))
        rows = np.concatenate([np.arange(start, stop) for start, stop in ranges]) if ranges else np.zeros(0, int)
        histograms[frame] = np.histogram(iou[rows], bins=IOU_BIN_EDGES)[0].tolist()
    return SplitStats(
        split=split,
        samples=len(samples),
        kinds={kind: kinds.get(kind, 0) for kind in SAMPLE_KINDS},
        image_pairs=len(pairs),
        object_types=_sorted_counts(pair["object_type"] for pair in pairs),
        receptacle_types=_sorted_counts(pair["receptacle_type"] for pair in pairs),
        mask_methods=_sorted_counts(pair["mask_method"] for pair in pairs),
        masks=confidence_summary(pairs),
        regions_per_image=regions_per_image,
        iou_histograms=histograms,
    )


def dataset_stats(contents: Contents, tokenisation: str = "words") -> DatasetStats:
    """Statistics of a built output; a pair belongs to the split of its samples."""
    iou = np.asarray(load_region_array(contents.root, "iou"))
    splits, used = [], set()
    for split in SPLITS:
        pairs = {pair["pair_index"]: pair for pair in contents.sample_pairs(contents.samples[split])}
        used.update(pairs)
        splits.append(_split_stats(split, contents.samples[split], [pairs[i] for i in sorted(pairs)], iou))
    text = text_stats(([i["text"] for i in pair["instructions"]] for pair in contents.pairs), tokenisation)
    by_type: dict[str, list[list[str]]] = {}
    for pair in contents.pairs:
        by_type.setdefault(task_type_of(pair["episode"]), []).append([i["text"] for i in pair["instructions"]])
    return DatasetStats(
        text=text,
        task_types={t: text_stats(by_type[t], tokenisation) for t in sorted(by_type)},
        samples_per_split={split: len(contents.samples[split]) for split in SPLITS},
        splits=tuple(splits),
        pairs_without_samples=len(contents.pair_by_index().keys() - used),
        shortfalls=contents.manifest.get("shortfalls"),
        masks=confidence_summary(list(contents.pairs)),
        mask_rejects=sum(r["reason"] == "mask_uncertain" for r in contents.rejects()),
        region_features=feature_description(contents.manifest.get("recipe") or {}),
    )


@dataclass(frozen=True)
class RootStats:
    """What an ALFRED root would contribute: the text table of all its pairs and per task type, and which of its
    pairs the detector's classes can name."""

    text: TextStats
    task_types: dict[str, TextStats]
    coverage: Coverage


def alfred_root_stats(
    root: Path,
    tokenisation: str = "words",
    task_types: tuple[str, ...] = TASK_TYPES,
    classes: tuple[tuple[str, ...], str] = (COCO_CLASSES, "coco"),
) -> RootStats:
    """The text table for the goal instructions (task_desc) of every pair (placement) the root yields: a pick-two
    episode's instructions count once per pair, as they enter the dataset; the coverage of those pairs by the
    detector's ``classes`` (names, what they are)."""
    from alfredfc.alfred.walk import walk_episodes

    scans = [scan for scan in walk_episodes(Path(root), TRAIN_VALID_SPLITS, tuple(task_types), False) if scan.pair]
    by_type: dict[str, list[list[str]]] = {}
    for scan in scans:
        by_type.setdefault(scan.episode.task_type, []).append([a.task_desc for a in scan.episode.annotations])
    return RootStats(
        text_stats((texts for t in by_type for texts in by_type[t]), tokenisation),
        {t: text_stats(by_type[t], tokenisation) for t in task_types if t in by_type},
        coverage(scan_pair_types(scans), *classes),
    )


def stats_to_json(stats: DatasetStats | RootStats) -> dict:
    return asdict(stats)


def format_root_stats(stats: RootStats) -> str:
    return "\n".join(
        [format_text_stats(stats.text), format_task_types(stats.task_types), format_coverage(stats.coverage)]
    )


def format_task_types(task_types: dict[str, TextStats]) -> str:
    """One line per task type: pairs, instructions, vocabulary, words, words per instruction."""
    lines = [f"{'task type':<36}{'pairs':>7}{'instructions':>14}{'vocabulary':>12}{'words':>9}{'per instr.':>12}"]
    lines += [
        f"{t:<36}{s.image_pairs:>7}{s.instructions:>14}{s.vocabulary:>12}{s.total_words:>9}{s.mean_words:>12.2f}"
        for t, s in task_types.items()
    ]
    return "\n".join(lines)


def format_text_stats(text: TextStats) -> str:
    return "\n".join(
        [
            f"image pairs            {text.image_pairs}",
            f"instructions           {text.instructions}",
            f"vocabulary size        {text.vocabulary}",
            f"total words            {text.total_words}",
            f"words per instruction  {text.mean_words:.2f}",
            f"(tokenisation: {text.tokenisation})",
        ]
    )


def _format_counts(counts: dict) -> str:
    return ", ".join(f"{key} {value}" for key, value in counts.items()) or "-"


def _format_regions(per_image: dict[int, int]) -> str:
    images = sum(per_image.values())
    if not images:
        return "-"
    total = sum(count * images_with for count, images_with in per_image.items())
    return f"min {min(per_image)}, mean {total / images:.1f}, max {max(per_image)} over {images} images"


def format_stats(stats: DatasetStats) -> str:
    lines = [format_text_stats(stats.text), format_task_types(stats.task_types)]
    lines.append(f"region features        {stats.region_features}")
    lines.append("samples                " + " / ".join(f"{s} {n}" for s, n in stats.samples_per_split.items()))
    lines.append(f"pairs in no split      {stats.pairs_without_samples}")
    bins = " ".join(f"{low:.1f}" for low in IOU_BIN_EDGES[:-1])
    for split in stats.splits:
        positives = split.kinds[POSITIVE_KIND.name]
        negatives = ", ".join(f"{kind.name} {split.kinds[kind.name]}" for kind in NEGATIVE_KINDS)
        lines += [
            "",
            f"[{split.split}] {split.samples} samples from {split.image_pairs} image pairs",
            f"  positives {positives}, negatives {split.samples - positives} ({negatives})",
            f"  object types ({len(split.object_types)}): {_format_counts(split.object_types)}",
            f"  receptacle types ({len(split.receptacle_types)}): {_format_counts(split.receptacle_types)}",
            f"  mask methods: {_format_counts(split.mask_methods)}",
            f"  {format_confidence_summary(split.masks)}",
        ]
        for frame in FRAMES:
            lines.append(f"  {frame} regions per image: {_format_regions(split.regions_per_image[frame])}")
        lines.append(f"  candidate IoU histogram, bins from {bins}:")
        for frame in FRAMES:
            lines.append(f"    {frame:<12} {' '.join(str(n) for n in split.iou_histograms[frame])}")
    lines += [
        "",
        format_confidence_summary(stats.masks, stats.mask_rejects),
        f"shortfalls: {stats.shortfalls if stats.shortfalls else 'none'}",
    ]
    return "\n".join(lines)


def samples_frame(out: Path):
    """Every sample of every split as a pandas DataFrame, with its image pair's fields joined in.

    One row per sample: the sample line's fields plus ``scene``, ``alfred_split``, ``object_type``,
    ``receptacle_type``, ``mask_method`` and ``pair_index`` of the pair its regions come from: the table to slice
    and group when looking at what a build made (``frame.groupby(["split", "negative_kind"]).size()``).
    """
    import pandas as pd

    contents = load_contents(out)
    pair_fields = ["pair_index", "scene", "alfred_split", "object_type", "receptacle_type", "mask_method"]
    pairs = pd.DataFrame([{name: pair[name] for name in pair_fields} for pair in contents.pairs], columns=pair_fields)
    rows = contents.all_samples()
    samples = pd.DataFrame(rows)
    if samples.empty:
        return samples
    samples["pair_index"] = [pair["pair_index"] for pair in contents.sample_pairs(rows)]
    return samples.merge(pairs, on="pair_index", how="left", validate="many_to_one")
