"""``alfredfc show``: the PNG has the boxes where the data says, in the documented colours."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from alfredfc.cli import main
from alfredfc.dataset.io import read_jsonl
from alfredfc.inspect.show import BLUE, GAP, ORANGE, RED

SCALE = 2  # render_sample's default for one sample


def _top_edge_colour(image: np.ndarray, box, x_offset: int) -> tuple[int, int, int]:
    x1, y1, x2, _ = (float(v) * SCALE for v in box)
    return tuple(int(c) for c in image[round(y1), x_offset + round((x1 + x2) / 2)])


def _sample_and_pair(out, frame: str):
    """A sample whose candidate in ``frame`` is a miss (IoU <= 0.3), so its box cannot hide the true one."""
    pairs = {p["episode"]: p for p in read_jsonl(out / "pairs.jsonl")}
    rows = [r for split in ("train", "val", "test") for r in read_jsonl(out / "samples" / f"{split}.jsonl")]
    sample = next(r for r in rows if r[f"{frame}_iou"] <= 0.3)
    return sample, pairs[sample["episode"]]


def _with_destination_miss(built: Path, copy: Path) -> Path:
    """A copy of the build whose first test sample has a missed destination candidate (region negatives replace
    the target by default, so no built sample has one)."""
    shutil.copytree(built, copy)
    path = copy / "samples" / "test.jsonl"
    rows = read_jsonl(path)
    pair = {p["episode"]: p for p in read_jsonl(copy / "pairs.jsonl")}[rows[0]["episode"]]
    iou = np.load(copy / "regions" / "iou.npy")
    miss = next(r for r in range(*pair["destination_regions"]) if iou[r] <= 0.3)
    rows[0] = {**rows[0], "destination_region": miss, "destination_iou": float(iou[miss])}
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return copy


@pytest.mark.parametrize("frame", ["target", "destination"])
def test_boxes_are_drawn_where_the_data_puts_them(built_dataset, tmp_path, frame):
    data = built_dataset if frame == "target" else _with_destination_miss(built_dataset, tmp_path / "data")
    sample, pair = _sample_and_pair(data, frame)
    png = tmp_path / "sample.png"
    assert main(["show", str(data), sample["sample_id"], "--out", str(png)]) == 0
    image = cv2.imread(str(png))
    assert image.shape[1] == 2 * 300 * SCALE + GAP and image.shape[0] > 300 * SCALE  # two frames and a caption
    offset = 0 if frame == "target" else 300 * SCALE + GAP
    candidate = np.load(data / "regions" / "boxes.npy")[sample[f"{frame}_region"]]
    assert _top_edge_colour(image, pair[f"{frame}_box"], offset) == (RED if frame == "target" else ORANGE)
    assert _top_edge_colour(image, candidate, offset) == BLUE
    caption = image[300 * SCALE :]
    assert (caption < 100).all(axis=2).sum() > 500  # dark text pixels on the white caption


def test_grid_is_a_sheet_of_the_filtered_samples(built_dataset, tmp_path):
    png = tmp_path / "grid.png"
    assert (
        main(["show", str(built_dataset), "--grid", "4", "--split", "test", "--kind", "none", "--out", str(png)]) == 0
    )
    sheet = cv2.imread(str(png))
    tile_width = 2 * 300 + GAP
    assert sheet.shape[1] == 2 * (tile_width + GAP) and sheet.shape[0] > 2 * 300


def test_unknown_sample_and_bad_arguments_fail_cleanly(built_dataset, tmp_path, capsys):
    assert main(["show", str(built_dataset), "no-such-id", "--out", str(tmp_path / "x.png")]) == 1
    assert "no sample with sample_id 'no-such-id'" in capsys.readouterr().err
    assert main(["show", str(built_dataset)]) == 2
    assert not (tmp_path / "x.png").exists()
