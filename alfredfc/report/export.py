"""The page of an export folder: what its Parquet rows and its copy of the build's manifest hold (an export has
no pairs.jsonl, rejects.jsonl or full region arrays, so those sections say so)."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

import alfredfc
from alfredfc.dataset.format import FRAMES, SPLITS
from alfredfc.errors import DatasetError
from alfredfc.inspect import show
from alfredfc.report.markup import charts, e, page, share_bar, table
from alfredfc.report.sections import (
    TENTHS,
    gallery_section,
    histogram,
    key_values,
    kinds_and_labels,
    manifest_section,
    paper_table,
    tenths_chart,
)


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
    """The page of an export folder."""
    from alfredfc.dataset.format import SAMPLE_FIELDS
    from alfredfc.export.layout import read_export, require_hub
    from alfredfc.export.reader import read_columns
    from alfredfc.export.schema import region_column

    require_hub()
    root = Path(root)
    meta = read_export(root)
    manifest = meta.get("build", {})
    region_fields = [region_column(frame, name) for frame in FRAMES for name in ("scores", "iou")]
    tables = {split: read_columns(root, split, [*SAMPLE_FIELDS, *region_fields]) for split in SPLITS}
    samples = {split: tables[split].select(list(SAMPLE_FIELDS)).to_pylist() for split in SPLITS}
    absent = '<p class="note">Not in an export: it carries the samples, not the build\'s {}.</p>'
    recall = manifest.get("recall_at_positive_iou") or {}
    sections = {
        "paper": _paper(samples),
        "composition": kinds_and_labels(samples),
        "rejects": absent.format("rejects.jsonl") + f"<p>Shortfalls the build recorded: "
        f"<code>{e(json.dumps(manifest.get('shortfalls')))}</code></p>",
        "masks": absent.format("pairs.jsonl (mask method and confidence per image pair)"),
        "coverage": absent.format("pairs.jsonl (the types of each image pair)"),
        "detection": absent.format("pairs.jsonl and regions/ (per type)")
        + table(
            ["frame", "ground truth found (the build's manifest)"],
            [[frame, share_bar(recall[frame])] for frame in FRAMES if frame in recall],
        ),
        "regions": "<p>The samples' candidate regions (an export keeps those and K context regions per frame).</p>"
        + charts(_candidate_charts(tables)),
        "gallery": gallery_section(
            root,
            samples,
            per_kind,
            seed,
            lambda chosen: _export_pictures(root, chosen),
            "target frame left, destination frame "
            "right, the sample's two candidates blue (an export has no ground-truth boxes).",
        ),
        "manifest": manifest_section(manifest) + "<h3>export</h3>" + key_values(_export_keys(meta)),
    }
    title = f"{manifest.get('name', 'alfredfc export')} {manifest.get('version', '')} (export)".strip()
    subtitle = f"{root} · {meta.get('created_by')} · report by alfredfc {alfredfc.__version__}"
    return page(title, subtitle, sections)


def _paper(samples: dict[str, list[dict]]) -> str:
    """The paper's table, counted over the instructions the samples use (an export has no pairs.jsonl)."""
    from alfredfc.inspect.text import text_stats

    instructions: dict[str, dict] = defaultdict(dict)
    for row in (row for split in SPLITS for row in samples[split]):
        instructions[row["instruction_episode"]][row["repeat_idx"]] = row["instruction"]
    text = text_stats(group.values() for group in instructions.values())
    counts = {split: len(samples[split]) for split in SPLITS}
    return (
        paper_table(
            text, counts, ("episodes whose instructions the samples use", "instructions the samples use"), "this export"
        )
        + '<p class="note">Counted over the instructions the samples use: an export has no pairs.jsonl.</p>'
    )


def _candidate_charts(tables: dict) -> dict[str, bytes]:
    """Histograms of the samples' candidates by detector score and by IoU, per split and frame."""
    from alfredfc.export.schema import region_column

    candidate_charts = {}
    for name, title in (("scores", "detector score"), ("iou", "IoU with the ground truth")):
        series = {
            f"{split} {frame}": histogram(tables[split].column(region_column(frame, name)).to_numpy(), TENTHS)
            for split in SPLITS
            for frame in FRAMES
        }
        candidate_charts[name] = tenths_chart(f"candidates by {title}", series, f"{title} (bin start)", "candidates")
    return candidate_charts


def _export_keys(meta: dict) -> dict:
    keys = ("format", "format_version", "created_by", "context_regions", "features_dtype", "build_manifest_sha256")
    return {key: meta[key] for key in keys if key in meta}
