"""PNG charts of ``dataset_stats`` for ``alfredfc stats --plot`` (matplotlib is the optional ``plot`` extra)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from alfredfc.inspect.stats import FRAMES, IOU_BIN_EDGES, DatasetStats
from alfredfc.stages.negatives import SAMPLE_KINDS


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise SystemExit("--plot needs matplotlib: pip install 'alfredfc[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grouped_bars(plt, path: Path, title: str, labels: list[str], series: dict[str, list[int]], horizontal=False):
    """One bar per (label, split), splits side by side."""
    size = (8, max(3, 0.25 * len(labels) * len(series) / 2)) if horizontal else (8, 4)
    figure, axes = plt.subplots(figsize=size)
    width = 0.8 / max(len(series), 1)
    positions = np.arange(len(labels))
    for k, (name, values) in enumerate(series.items()):
        offset = positions + (k - (len(series) - 1) / 2) * width
        (axes.barh if horizontal else axes.bar)(offset, values, width, label=name)
    if horizontal:
        axes.set_yticks(positions, labels, fontsize=7)
        axes.invert_yaxis()
    else:
        axes.set_xticks(positions, labels)
    axes.set_title(title)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def plot_stats(stats: DatasetStats, directory: Path) -> list[Path]:
    """Samples per kind, object and receptacle types, regions per image and candidate IoUs, per split."""
    plt = _pyplot()
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    splits = stats.splits
    written = [_grouped_bars(plt, directory / "samples_by_kind.png", "samples by negative kind",
                             list(SAMPLE_KINDS), {s.split: [s.kinds[k] for k in SAMPLE_KINDS] for s in splits})]
    for field in ("object_types", "receptacle_types"):
        names = sorted({name for s in splits for name in getattr(s, field)})
        series = {s.split: [getattr(s, field).get(name, 0) for name in names] for s in splits}
        written.append(_grouped_bars(plt, directory / f"{field}.png", f"image pairs by {field.replace('_', ' ')}",
                                     names, series, horizontal=True))
    for frame in FRAMES:
        bins = [f"{low:.1f}" for low in IOU_BIN_EDGES[:-1]]
        series = {s.split: s.iou_histograms[frame] for s in splits}
        written.append(_grouped_bars(plt, directory / f"iou_{frame}.png", f"{frame} candidates by IoU (bin start)",
                                     bins, series))
        counts = sorted({n for s in splits for n in s.regions_per_image[frame]})
        series = {s.split: [s.regions_per_image[frame].get(n, 0) for n in counts] for s in splits}
        written.append(_grouped_bars(plt, directory / f"regions_per_{frame}_image.png",
                                     f"{frame} images by number of regions", [str(n) for n in counts], series))
    return written
