"""The sections a build's page and an export's share, fed by either: the paper's table, samples by kind and
label, the gallery, the provenance."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from alfredfc.dataset.format import SPLITS
from alfredfc.dataset.kinds import SAMPLE_KINDS
from alfredfc.errors import DatasetError
from alfredfc.inspect import show
from alfredfc.inspect.plot import grouped_bars
from alfredfc.inspect.stats import IOU_BIN_EDGES
from alfredfc.inspect.text import TextStats
from alfredfc.recipe.build import feature_description
from alfredfc.report.markup import Raw, data_img, e, table

# The paper, Sec. V-A: "1099 image-pairs ... 3452 instructions ... a vocabulary size of 646 words, a total of 29113
# words, and an average sentence length of 8.4 words ... 4420, 642, and 686 samples".
PAPER_TEXT = TextStats(1099, 3452, 646, 29113, 8.4, "not stated")
PAPER_SAMPLES = {"train": 4420, "val": 642, "test": 686}
TENTHS = IOU_BIN_EDGES  # the bins of every [0, 1] histogram: IoU, scores, mask confidence
JPEG_QUALITY = 90  # the gallery's pictures: a quarter of their PNG bytes, the boxes still crisp
JPEG_QUALITY = 90  # the gallery's pictures: a quarter of their PNG bytes, the boxes still crisp


def histogram(values, edges) -> list[int]:
    return np.histogram(np.asarray(values, np.float64), bins=edges)[0].tolist()


def tenths_chart(title: str, series: dict[str, list[int]], xlabel: str, ylabel: str) -> bytes:
    """Grouped bars over the tenths of [0, 1] (IoU, score, confidence): ``series`` from ``histogram(..., TENTHS)``."""
    return grouped_bars(title, [f"{low:.1f}" for low in TENTHS[:-1]], series, xlabel=xlabel, ylabel=ylabel)


def paper_table(text: TextStats, samples_per_split: dict[str, int], counted: tuple[str, str], column: str) -> str:
    """The paper's Sec. V-A figures beside ours; ``counted`` names the first two rows (what they count over)."""
    rows = [
        [counted[0], PAPER_TEXT.image_pairs, text.image_pairs],
        [counted[1], PAPER_TEXT.instructions, text.instructions],
        ["vocabulary size", PAPER_TEXT.vocabulary, text.vocabulary],
        ["total words", PAPER_TEXT.total_words, text.total_words],
        ["words per instruction", PAPER_TEXT.mean_words, round(text.mean_words, 2)],
    ]
    rows += [[f"{split} samples", PAPER_SAMPLES[split], samples_per_split[split]] for split in SPLITS]
    return table(["", "paper", column], rows)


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


def key_values(mapping: dict) -> str:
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
            parts.append(f"<h3>{e(key)}</h3>" + key_values(value))
    parts.append("<h3>recipe</h3><pre>" + e(json.dumps(manifest.get("recipe"), indent=2, sort_keys=True)) + "</pre>")
    return "".join(parts)
