"""``alfredfc report``: one self-contained HTML page about a build, to look at in a browser.

What a person checks after a build, in one place: the paper's table beside the build's, the samples of each kind
and label per split, the rejects by stage and reason, the masks, which types the detector can name, how often it
found the ground truth, the regions, a gallery of samples as ``show`` draws them, and the manifest's provenance. The
page has no script and reaches nothing: charts (PNG) and pictures (JPEG) are data URIs, and a
Content-Security-Policy forbids the rest. Every string that comes from the data (instructions, type names, file
names, messages, the recipe) goes through ``html.escape``, so a crowd worker's ``<script>`` is shown as text.
"""

from __future__ import annotations

from pathlib import Path

from alfredfc.dataset.io import write_bytes_atomic


def report(path: Path, per_kind: int = 1, seed: int = 0) -> str:
    """The page of a build folder, or of an export folder (it has export.json)."""
    from alfredfc.dataset.format import load_contents
    from alfredfc.export.layout import EXPORT_JSON
    from alfredfc.report.build import build_report
    from alfredfc.report.export import export_report

    path = Path(path)
    if (path / EXPORT_JSON).is_file():
        return export_report(path, per_kind, seed)
    return build_report(load_contents(path), per_kind, seed)


def write_report(path: Path, text: str) -> Path:
    write_bytes_atomic(Path(path), text.encode("utf-8"))
    return Path(path)
