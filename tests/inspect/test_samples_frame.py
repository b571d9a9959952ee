"""The pandas view of a build: one row per sample, pair fields joined, counts equal to the files'."""

from __future__ import annotations

from alfredfc.dataset.format import PAIRS, SPLITS, samples_file
from alfredfc.dataset.io import read_jsonl
from alfredfc.dataset.kinds import SAMPLE_KINDS
from alfredfc.inspect.stats import samples_frame


def test_samples_frame_has_one_row_per_sample_with_its_pair(built_dataset):
    frame = samples_frame(built_dataset)
    lines = {split: read_jsonl(built_dataset / samples_file(split)) for split in SPLITS}
    assert len(frame) == sum(len(rows) for rows in lines.values())
    assert frame.groupby("split").size().to_dict() == {s: len(rows) for s, rows in lines.items() if rows}
    pairs = {p["episode"]: p for p in read_jsonl(built_dataset / PAIRS)}
    for row in frame.itertuples():
        pair = pairs[row.episode]
        assert (row.object_type, row.receptacle_type, row.pair_index) == (
            pair["object_type"],
            pair["receptacle_type"],
            pair["pair_index"],
        )
    assert set(frame["negative_kind"]) <= set(SAMPLE_KINDS)
