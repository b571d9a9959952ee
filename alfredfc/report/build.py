"""The page of a finished build: the shared sections, and those only a build has (rejects, masks, coverage,
detection, regions: from pairs.jsonl, rejects.jsonl and the region arrays)."""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np

import alfredfc
from alfredfc.alfred.manifest import task_type_of
from alfredfc.dataset.format import FRAMES, Contents, load_region_array
from alfredfc.inspect import show
from alfredfc.inspect.coverage import coverage
from alfredfc.inspect.plot import stats_charts
from alfredfc.inspect.stats import DatasetStats, dataset_stats
from alfredfc.recipe.classes import described_class_names
from alfredfc.report.markup import Raw, charts, e, page, share_bar, table
from alfredfc.report.sections import (
    TENTHS,
    gallery_section,
    histogram,
    kinds_and_labels,
    manifest_section,
    paper_table,
    tenths_chart,
)
from alfredfc.stages.assemble import ground_truth_found


def build_report(contents: Contents, per_kind: int = 1, seed: int = 0) -> str:
    """The page of a finished build."""
    manifest = contents.manifest
    stats = dataset_stats(contents)
    all_charts = stats_charts(stats)
    sections = {
        "paper": paper_section(stats),
        "composition": composition_section(stats, contents, all_charts),
        "rejects": rejects_section(contents),
        "masks": masks_section(stats, contents),
        "coverage": coverage_section(contents),
        "detection": detection_section(contents),
        "regions": regions_section(stats, contents, all_charts),
        "gallery": gallery_section(
            contents.root,
            contents.samples,
            per_kind,
            seed,
            lambda rows: [show.render_sample(contents, row, scale=1) for row in rows],
            "target frame left, destination frame right; ground-truth target box red, "
            "destination box orange, the sample's two candidates blue.",
        ),
        "manifest": manifest_section(manifest),
    }
    title = f"{manifest.get('name', 'alfredfc build')} {manifest.get('version', '')}".strip()
    subtitle = (
        f"{contents.root} · format {manifest.get('format_version')} · built by "
        f"{manifest.get('created_by')} · report by alfredfc {alfredfc.__version__}"
    )
    return page(title, subtitle, sections)


def paper_section(stats: DatasetStats) -> str:
    text = stats.text
    return (
        paper_table(text, stats.samples_per_split, ("image pairs", "instructions"), "this build")
        + f'<p class="note">Words counted with the <code>{e(text.tokenisation)}</code> tokenisation '
        f"(alfredfc/inspect/text.py); the paper does not say how it counted. {stats.pairs_without_samples} "
        "image pairs gave no sample; samples short of the recipe's split sizes: "
        f"<code>{e(json.dumps(stats.shortfalls))}</code>.</p>"
    )


def composition_section(stats: DatasetStats, contents: Contents, all_charts: dict[str, bytes]) -> str:
    types = [
        [
            s.split,
            s.image_pairs,
            ", ".join(f"{k} {v}" for k, v in s.object_types.items()),
            ", ".join(f"{k} {v}" for k, v in s.receptacle_types.items()),
        ]
        for s in stats.splits
    ]
    return (
        kinds_and_labels(contents.samples)
        + "<h3>Image pairs by object and receptacle type</h3>"
        + table(["split", "image pairs", "object types", "receptacle types"], types)
        + charts({name: all_charts[name] for name in ("samples_by_kind", "object_types", "receptacle_types")})
    )


def rejects_section(contents: Contents) -> str:
    rejects = contents.rejects()
    if not rejects:
        return "<p>No episode was rejected.</p>"
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for line in rejects:
        groups[(line["stage"], line["reason"])].append(line)
    rows = [
        [stage, reason, len(lines), Raw(f"<code>{e(lines[0]['episode'])}</code><br>{e(lines[0]['message'])}")]
        for (stage, reason), lines in sorted(groups.items(), key=lambda item: (-len(item[1]), item[0]))
    ]
    return f"<p>{len(rejects)} source episodes are not in the dataset (rejects.jsonl).</p>" + table(
        ["stage", "reason", "episodes", "an example: episode and message"], rows
    )


def masks_section(stats: DatasetStats, contents: Contents) -> str:
    methods = sorted({m for s in stats.splits for m in s.mask_methods})
    rows = [[s.split] + [s.mask_methods.get(m, 0) for m in methods] for s in stats.splits]
    summary = stats.masks
    rejected = [r["mask_confidence"] for r in contents.rejects() if "mask_confidence" in r]
    series = {
        method: histogram([p["mask_confidence"] for p in contents.pairs if p["mask_method"] == method], TENTHS)
        for method in methods
    }
    series["rejected (mask_uncertain)"] = histogram(rejected, TENTHS)
    chart = tenths_chart(
        "mask confidence (replay masks are exact: 1.0)", series, "confidence (bin start)", "image pairs"
    )
    estimated = (
        ""
        if summary["min_confidence"] is None
        else f" Estimated and detected masks: confidence min {summary['min_confidence']:.2f}, mean "
        f"{summary['mean_confidence']:.2f}, {summary['uncertain_kept']} kept flagged mask_uncertain."
    )
    return (
        table(["split"] + methods, rows)
        + f"<p>{stats.mask_rejects} pairs rejected as mask_uncertain.{e(estimated)}</p>"
        + charts({"mask confidence": chart})
    )


def coverage_section(contents: Contents) -> str:
    """Which of the build's pairs the detector's classes can name (``alfredfc.inspect.coverage``)."""
    classes = described_class_names(contents.manifest.get("detector", {}))
    if classes is None:
        return "<p>The class-names file the build read is no longer where the manifest says: no coverage.</p>"
    pairs = [
        (task_type_of(p["episode"]), p["alfred_split"], p["object_type"], p["receptacle_type"]) for p in contents.pairs
    ]
    found = coverage(pairs, *classes)
    rows = [
        [name, row.pairs, *(share_bar(part / max(row.pairs, 1)) for part in (row.target, row.destination, row.both))]
        for name, row in [*found.task_types.items(), *found.splits.items()]
    ]
    unnamed = "".join(
        f"<p>{side} types it cannot name (pairs): "
        + e(", ".join(f"{name} {count}" for name, count in types.items()) or "none")
        + "</p>"
        for side, types in (("target", found.unnamed_targets), ("destination", found.unnamed_destinations))
    )
    return (
        f"<p>Share of image pairs whose target type and destination type the detector's classes "
        f"({e(found.classes)}) can name: a type without a class gets a positive only where a box of another class "
        "happens to fit it.</p>" + table(["pairs of", "pairs", "target", "destination", "both"], rows) + unnamed
    )


def detection_section(contents: Contents) -> str:
    threshold = float(contents.manifest.get("recipe", {}).get("samples", {}).get("positive_iou", 0.7))
    pairs = list(contents.pairs)
    found = ground_truth_found(np.asarray(load_region_array(contents.root, "iou")), pairs, threshold)
    parts = [
        (
            f"<p>Share of image pairs whose ground-truth box has a region at IoU &ge; {threshold:g} (the positive "
            "threshold): it bounds which pairs can give positive samples.</p>"
        )
    ]
    overall = []
    for frame in FRAMES:
        hits = sum(h[frame] for h in found)
        overall.append([frame, len(pairs), hits, share_bar(hits / max(len(pairs), 1))])
    parts.append(table(["frame", "pairs", "found", "share"], overall) + '<div class="cols">')
    for frame, field in (("target", "object_type"), ("destination", "receptacle_type")):
        per_type: dict[str, list[int]] = defaultdict(lambda: [0, 0])
        for pair, hits in zip(pairs, found):
            per_type[pair[field]][0] += 1
            per_type[pair[field]][1] += hits[frame]
        rows = [
            [name, total, hit, share_bar(hit / total)]
            for name, (total, hit) in sorted(per_type.items(), key=lambda item: (-item[1][0], item[0]))
        ]
        parts.append(
            f"<div><h3>{frame} ground truth by {field.replace('_', ' ')}</h3>"
            + table([field.replace("_", " "), "pairs", "found", "share"], rows)
            + "</div>"
        )
    return "".join(parts) + "</div>"


def regions_section(stats: DatasetStats, contents: Contents, all_charts: dict[str, bytes]) -> str:
    scores = np.asarray(load_region_array(contents.root, "scores"))
    frames = np.asarray(load_region_array(contents.root, "frame"))
    series = {frame: histogram(scores[frames == k], TENTHS) for k, frame in enumerate(FRAMES)}
    score_chart = tenths_chart("detector scores of all regions", series, "score (bin start)", "regions")
    rows = []
    for s in stats.splits:
        for frame in FRAMES:
            per_image = s.regions_per_image[frame]
            images = sum(per_image.values())
            total = sum(n * count for n, count in per_image.items())
            rows.append(
                [
                    s.split,
                    frame,
                    images,
                    min(per_image, default=0),
                    round(total / images, 1) if images else 0,
                    max(per_image, default=0),
                ]
            )
    return table(["split", "frame", "images", "min regions", "mean", "max"], rows) + charts(
        {
            **{f"regions_per_{frame}_image": all_charts[f"regions_per_{frame}_image"] for frame in FRAMES},
            **{f"iou_{frame}": all_charts[f"iou_{frame}"] for frame in FRAMES},
            "scores": score_chart,
        }
    )
