"""``alfredfc report``: one self-contained HTML page about a build, to look at in a browser.

What a person checks after a build, in one place: the paper's table beside the build's, the samples of each kind
and label per split, the rejects by stage and reason, the masks, how often the detector found the ground truth,
the regions, a gallery of samples as ``show`` draws them, and the manifest's provenance. The page has no script
and reaches nothing: charts (PNG) and pictures (JPEG) are data URIs, and a Content-Security-Policy forbids the rest.
Every string that comes from the data (instructions, type names, file names, messages, the recipe) goes through
``html.escape``, so a crowd worker's ``<script>`` is shown as text.
"""

from __future__ import annotations

import base64
import html
import json
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

import alfredfc
from alfredfc.dataset.format import FRAMES, SPLITS, Contents, load_region_array
from alfredfc.dataset.io import write_bytes_atomic
from alfredfc.dataset.kinds import SAMPLE_KINDS
from alfredfc.errors import DatasetError
from alfredfc.inspect import show
from alfredfc.inspect.plot import grouped_bars, stats_charts
from alfredfc.inspect.stats import IOU_BIN_EDGES, DatasetStats, dataset_stats
from alfredfc.inspect.text import TextStats
from alfredfc.recipe.build import feature_description
from alfredfc.stages.assemble import ground_truth_found

# The paper, Sec. V-A: "1099 image-pairs ... 3452 instructions ... a vocabulary size of 646 words, a total of 29113
# words, and an average sentence length of 8.4 words ... 4420, 642, and 686 samples".
PAPER_TEXT = TextStats(1099, 3452, 646, 29113, 8.4, "not stated")
PAPER_SAMPLES = {"train": 4420, "val": 642, "test": 686}
TENTHS = IOU_BIN_EDGES  # the bins of every [0, 1] histogram: IoU, scores, mask confidence
JPEG_QUALITY = 90  # the gallery's pictures: a quarter of their PNG bytes, the boxes still crisp
CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"
SECTIONS = (
    ("paper", "The paper's table and this build's"),
    ("composition", "Composition per split"),
    ("rejects", "Rejects"),
    ("masks", "Masks of the placed object"),
    ("detection", "Detection"),
    ("regions", "Regions"),
    ("gallery", "Gallery"),
    ("manifest", "Provenance"),
)
STYLE = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d2330; margin: 0;
       background: #f4f5f7; }
header { background: #1f2a44; color: #fff; padding: 18px 32px; }
header h1 { margin: 0 0 4px; font-size: 24px; }
header p { margin: 0; color: #c9d1e3; }
nav { padding: 8px 32px; background: #e6e9ef; font-size: 14px; }
nav a { margin-right: 14px; color: #1f4fa8; text-decoration: none; }
main { max-width: 1240px; margin: 0 auto; padding: 8px 32px 40px; }
section { background: #fff; border-radius: 6px; box-shadow: 0 1px 3px rgba(0,0,0,.12); padding: 6px 22px 18px;
          margin: 18px 0; }
h2 { font-size: 19px; border-bottom: 2px solid #e6e9ef; padding-bottom: 6px; }
h3 { font-size: 16px; margin: 18px 0 6px; }
table { border-collapse: collapse; margin: 6px 0 12px; font-size: 14px; }
th, td { border-bottom: 1px solid #e3e6eb; padding: 4px 10px; text-align: left; vertical-align: top; }
th { background: #f0f2f5; font-weight: 600; }
td.n { text-align: right; font-variant-numeric: tabular-nums; }
.bar { display: inline-block; height: 10px; background: #3b6fd4; border-radius: 2px; vertical-align: middle; }
.charts { display: flex; flex-wrap: wrap; gap: 12px; }
.charts img { width: calc(50% - 8px); border: 1px solid #e3e6eb; }
.cols { display: flex; flex-wrap: wrap; gap: 0 32px; align-items: flex-start; }
.gallery { display: flex; flex-wrap: wrap; gap: 16px; }
figure { margin: 0; width: calc(50% - 8px); }
figure img { width: 100%; border: 1px solid #d5d9e0; }
figcaption { font-size: 13px; color: #384050; }
pre { background: #f6f8fa; padding: 10px; overflow: auto; font-size: 12px; max-height: 420px; }
.note { color: #5a6270; font-size: 13px; }
.quote { font-style: italic; }
"""


def e(value) -> str:
    """Escape any value for HTML text or a quoted attribute."""
    return html.escape(str(value), quote=True)


@dataclass(frozen=True)
class Raw:
    """A table cell that is already HTML (made here from escaped parts)."""

    html: str


def _cell(value, number: bool) -> str:
    if isinstance(value, Raw):
        return f"<td>{value.html}</td>"
    if isinstance(value, float):
        value = f"{value:.3g}" if abs(value) < 1 else f"{value:.1f}"
    return f'<td class="n">{e(value)}</td>' if number else f"<td>{e(value)}</td>"


def table(headers: list, rows: list[list]) -> str:
    head = "".join(f"<th>{e(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(_cell(v, isinstance(v, (int, float)) and not isinstance(v, bool)) for v in row) + "</tr>"
        for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def data_img(data: bytes, alt: str, kind: str = "png") -> str:
    return f'<img src="data:image/{kind};base64,{base64.b64encode(data).decode("ascii")}" alt="{e(alt)}">'


def charts(pngs: dict[str, bytes]) -> str:
    return '<div class="charts">' + "".join(data_img(data, name) for name, data in pngs.items()) + "</div>"


def share_bar(share: float) -> Raw:
    return Raw(f'<span class="bar" style="width:{round(120 * share)}px"></span> {share:.1%}')


def histogram(values, edges) -> list[int]:
    return np.histogram(np.asarray(values, np.float64), bins=edges)[0].tolist()


# ---------------------------------------------------------------- sections of a build folder


def paper_section(stats: DatasetStats) -> str:
    text = stats.text
    rows = [
        ["image pairs", PAPER_TEXT.image_pairs, text.image_pairs],
        ["instructions", PAPER_TEXT.instructions, text.instructions],
        ["vocabulary size", PAPER_TEXT.vocabulary, text.vocabulary],
        ["total words", PAPER_TEXT.total_words, text.total_words],
        ["words per instruction", PAPER_TEXT.mean_words, round(text.mean_words, 2)],
    ]
    rows += [[f"{split} samples", PAPER_SAMPLES[split], stats.samples_per_split[split]] for split in SPLITS]
    return (
        table(["", "paper", "this build"], rows)
        + f'<p class="note">Words counted with the <code>{e(text.tokenisation)}</code> tokenisation '
        f"(alfredfc/inspect/text.py); the paper does not say how it counted. {stats.pairs_without_samples} "
        "image pairs gave no sample; samples short of the recipe's split sizes: "
        f"<code>{e(json.dumps(stats.shortfalls))}</code>.</p>"
    )


def kinds_and_labels(samples: dict[str, list[dict]]) -> str:
    """Samples per kind and per label, splits side by side (from the sample lines, of a build or an export)."""
    kinds = {split: Counter(row["negative_kind"] for row in samples[split]) for split in SPLITS}
    rows = [[kind] + [kinds[split][kind] for split in SPLITS] for kind in SAMPLE_KINDS]
    rows.append(["all"] + [len(samples[split]) for split in SPLITS])
    labels = []
    for field in ("y_targ", "y_dest", "y"):
        counts = {split: Counter(row[field] for row in samples[split]) for split in SPLITS}
        labels += [[f"{field} = {value}"] + [counts[split][value] for split in SPLITS] for value in (1, 0)]
    return (
        '<div class="cols"><div><h3>Samples by kind (none = positive)</h3>'
        + table(["kind", *SPLITS], rows)
        + "</div><div><h3>Samples by label</h3>"
        + table(["label", *SPLITS], labels)
        + "</div></div>"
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
    chart = grouped_bars(
        "mask confidence (replay masks are exact: 1.0)",
        [f"{low:.1f}" for low in TENTHS[:-1]],
        series,
        xlabel="confidence (bin start)",
        ylabel="image pairs",
    )
    estimated = (
        ""
        if summary["min_confidence"] is None
        else f" Estimated masks: confidence min {summary['min_confidence']:.2f}, mean "
        f"{summary['mean_confidence']:.2f}, {summary['uncertain_kept']} kept flagged mask_uncertain."
    )
    return (
        table(["split"] + methods, rows)
        + f"<p>{stats.mask_rejects} pairs rejected as mask_uncertain.{e(estimated)}</p>"
        + charts({"mask confidence": chart})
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
    score_chart = grouped_bars(
        "detector scores of all regions",
        [f"{low:.1f}" for low in TENTHS[:-1]],
        series,
        xlabel="score (bin start)",
        ylabel="regions",
    )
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


def gallery_section(root: Path, samples: dict[str, list[dict]], per_kind: int, seed: int, draw, legend: str) -> str:
    """``per_kind`` random samples of every kind per split, each drawn by ``draw(sample lines) -> BGR pictures``."""
    parts = [f'<p class="note">As <code>alfredfc show</code> draws them: {legend}</p>']
    for split in SPLITS:
        chosen, missing = [], []
        for kind in SAMPLE_KINDS:
            try:
                chosen += show.choose_rows(root, list(samples[split]), per_kind, seed, split, kind)
            except ValueError:
                missing.append(kind)
        figures = []
        for sample, image in zip(chosen, draw(chosen)):
            ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            if not ok:
                raise DatasetError(f"{root}: could not encode the picture of {sample['sample_id']}")
            figures.append(
                f"<figure>{data_img(jpeg.tobytes(), sample['sample_id'], 'jpeg')}<figcaption><b>"
                f'{e(sample["negative_kind"])}</b> {e(sample["sample_id"])}: <span class="quote">'
                f"&ldquo;{e(sample['instruction'])}&rdquo;</span></figcaption></figure>"
            )
        figures += [f"<figure><figcaption>no sample of kind {e(kind)}</figcaption></figure>" for kind in missing]
        parts.append(f'<h3>{e(split)}</h3><div class="gallery">{"".join(figures)}</div>')
    return "".join(parts)


def _key_values(mapping: dict) -> str:
    rows = [
        [key, Raw(f"<code>{e(value if isinstance(value, str) else json.dumps(value, sort_keys=True))}</code>")]
        for key, value in mapping.items()
    ]
    return table(["key", "value"], rows)


def manifest_section(manifest: dict) -> str:
    parts = ["<h3>region features</h3><p>" + e(feature_description(manifest.get("recipe") or {})) + "</p>"]
    for key in ("source", "detector", "environment"):
        value = manifest.get(key)
        if isinstance(value, dict):
            parts.append(f"<h3>{e(key)}</h3>" + _key_values(value))
    parts.append("<h3>recipe</h3><pre>" + e(json.dumps(manifest.get("recipe"), indent=2, sort_keys=True)) + "</pre>")
    return "".join(parts)


# ---------------------------------------------------------------- the page


def page(title: str, subtitle: str, sections: dict[str, str]) -> str:
    nav = "".join(f'<a href="#{key}">{e(name)}</a>' for key, name in SECTIONS)
    body = "".join(f'<section id="{key}"><h2>{e(name)}</h2>{sections[key]}</section>' for key, name in SECTIONS)
    return (
        '<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
        f'<meta name="viewport" content="width=device-width, initial-scale=1"><title>{e(title)}</title>'
        f"<style>{STYLE}</style></head><body><header><h1>{e(title)}</h1><p>{e(subtitle)}</p></header>"
        f"<nav>{nav}</nav><main>{body}</main></body></html>\n"
    )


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


def _export_pictures(root: Path, rows: list[dict]) -> list[np.ndarray]:
    """Draw export rows: their images are read shard by shard, keeping only the chosen rows' (flat memory)."""
    import pyarrow.parquet as pq

    from alfredfc.export.reader import split_files
    from alfredfc.export.schema import image_column, region_column

    wanted = {row["sample_id"]: row for row in rows}
    columns = ["sample_id"] + [
        name for frame in FRAMES for name in (image_column(frame), region_column(frame, "boxes"))
    ]
    pictures: dict[str, np.ndarray] = {}
    for path in (path for split in sorted({row["split"] for row in rows}) for path in split_files(root, split)):
        for batch in pq.ParquetFile(path).iter_batches(batch_size=64, columns=columns):
            for line in batch.to_pylist():
                row = wanted.get(line["sample_id"])
                if row is None:
                    continue
                frames = {
                    frame: cv2.imdecode(np.frombuffer(line[image_column(frame)]["bytes"], np.uint8), cv2.IMREAD_COLOR)
                    for frame in FRAMES
                }
                if any(frame is None for frame in frames.values()):
                    raise DatasetError(f"{path}: an image of {row['sample_id']} cannot be decoded")
                candidates = {frame: line[region_column(frame, "boxes")] for frame in FRAMES}
                pictures[row["sample_id"]] = show.draw_sample(row, frames, candidates, None, "", scale=1)
    return [pictures[row["sample_id"]] for row in rows]


def export_report(root: Path, per_kind: int = 1, seed: int = 0) -> str:
    """The page of an export folder: what its Parquet rows and its copy of the build's manifest hold (an export
    has no pairs.jsonl, rejects.jsonl or full region arrays, so those sections say so)."""
    from alfredfc.dataset.format import SAMPLE_FIELDS
    from alfredfc.export.layout import read_export, require_hub
    from alfredfc.export.reader import read_columns
    from alfredfc.export.schema import region_column
    from alfredfc.inspect.text import text_stats

    require_hub()
    root = Path(root)
    meta = read_export(root)
    manifest = meta.get("build", {})
    region_fields = [region_column(frame, name) for frame in FRAMES for name in ("scores", "iou")]
    tables = {split: read_columns(root, split, [*SAMPLE_FIELDS, *region_fields]) for split in SPLITS}
    samples = {split: tables[split].select(list(SAMPLE_FIELDS)).to_pylist() for split in SPLITS}
    instructions: dict[str, dict] = defaultdict(dict)
    for row in (row for split in SPLITS for row in samples[split]):
        instructions[row["instruction_episode"]][row["repeat_idx"]] = row["instruction"]
    text = text_stats(group.values() for group in instructions.values())
    rows = [
        ["episodes whose instructions the samples use", PAPER_TEXT.image_pairs, text.image_pairs],
        ["instructions the samples use", PAPER_TEXT.instructions, text.instructions],
        ["vocabulary size", PAPER_TEXT.vocabulary, text.vocabulary],
        ["total words", PAPER_TEXT.total_words, text.total_words],
        ["words per instruction", PAPER_TEXT.mean_words, round(text.mean_words, 2)],
    ]
    rows += [[f"{split} samples", PAPER_SAMPLES[split], len(samples[split])] for split in SPLITS]
    absent = '<p class="note">Not in an export: it carries the samples, not the build\'s {}.</p>'
    recall = manifest.get("recall_at_positive_iou") or {}
    candidate_charts = {}
    for name, title in (("scores", "detector score"), ("iou", "IoU with the ground truth")):
        series = {
            f"{split} {frame}": histogram(tables[split].column(region_column(frame, name)).to_numpy(), TENTHS)
            for split in SPLITS
            for frame in FRAMES
        }
        candidate_charts[name] = grouped_bars(
            f"candidates by {title}",
            [f"{low:.1f}" for low in TENTHS[:-1]],
            series,
            xlabel=f"{title} (bin start)",
            ylabel="candidates",
        )
    sections = {
        "paper": table(["", "paper", "this export"], rows)
        + '<p class="note">Counted over the instructions the samples use: an export has no pairs.jsonl.</p>',
        "composition": kinds_and_labels(samples),
        "rejects": absent.format("rejects.jsonl") + f"<p>Shortfalls the build recorded: "
        f"<code>{e(json.dumps(manifest.get('shortfalls')))}</code></p>",
        "masks": absent.format("pairs.jsonl (mask method and confidence per image pair)"),
        "detection": absent.format("pairs.jsonl and regions/ (per type)")
        + table(
            ["frame", "ground truth found (the build's manifest)"],
            [[frame, share_bar(recall[frame])] for frame in FRAMES if frame in recall],
        ),
        "regions": "<p>The samples' candidate regions (an export keeps those and K context regions per frame).</p>"
        + charts(candidate_charts),
        "gallery": gallery_section(
            root,
            samples,
            per_kind,
            seed,
            lambda chosen: _export_pictures(root, chosen),
            "target frame left, destination frame "
            "right, the sample's two candidates blue (an export has no ground-truth boxes).",
        ),
        "manifest": manifest_section(manifest)
        + "<h3>export</h3>"
        + _key_values(
            {
                key: meta[key]
                for key in (
                    "format",
                    "format_version",
                    "created_by",
                    "context_regions",
                    "features_dtype",
                    "build_manifest_sha256",
                )
                if key in meta
            }
        ),
    }
    title = f"{manifest.get('name', 'alfredfc export')} {manifest.get('version', '')} (export)".strip()
    subtitle = f"{root} · {meta.get('created_by')} · report by alfredfc {alfredfc.__version__}"
    return page(title, subtitle, sections)


def report(path: Path, per_kind: int = 1, seed: int = 0) -> str:
    """The page of a build folder, or of an export folder (it has export.json)."""
    from alfredfc.dataset.format import load_contents
    from alfredfc.export.layout import EXPORT_JSON

    path = Path(path)
    if (path / EXPORT_JSON).is_file():
        return export_report(path, per_kind, seed)
    return build_report(load_contents(path), per_kind, seed)


def write_report(path: Path, text: str) -> Path:
    write_bytes_atomic(Path(path), text.encode("utf-8"))
    return Path(path)
