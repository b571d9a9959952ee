"""A sample joins its pair by pair_index (its target region's row), never by its episode's name: an episode may give
several pairs (one per placement). Proven on a real build in which two pairs are made to share one episode id."""

from __future__ import annotations

import json
import shutil

import numpy as np

from alfredfc.dataset.format import PAIRS, SPLITS, load_contents, samples_file
from alfredfc.dataset.items import frame_context, load_region_arrays
from alfredfc.dataset.loader import FetchCarryDataset
from alfredfc.inspect.show import render_sample
from alfredfc.inspect.stats import dataset_stats, samples_frame


def two_pairs_one_episode(built_dataset, tmp_path):
    """A copy of the build whose pairs B and A carry A's episode id (B's samples say so too): (root, A, B)."""
    root = tmp_path / "build"
    shutil.copytree(built_dataset, root)
    pairs = [json.loads(line) for line in (root / PAIRS).read_text().splitlines()]
    used = {s["episode"] for split in SPLITS for s in load_contents(built_dataset).samples[split]}
    first, second = [p for p in pairs if p["episode"] in used][:2]
    old, new = second["episode"], first["episode"]
    second["episode"] = new
    (root / PAIRS).write_text("".join(json.dumps(p) + "\n" for p in pairs))
    for split in SPLITS:
        path = root / samples_file(split)
        rows = [json.loads(line) for line in path.read_text().splitlines()]
        for row in rows:
            row.update({key: new for key in ("episode", "instruction_episode") if row[key] == old})
        path.write_text("".join(json.dumps(row) + "\n" for row in rows))
    return root, first, second


def test_two_pairs_of_one_episode_each_keep_their_regions(built_dataset, tmp_path):
    root, first, second = two_pairs_one_episode(built_dataset, tmp_path)
    contents = load_contents(root)
    arrays = load_region_arrays(root)
    seen = set()
    for split in SPLITS:
        samples = contents.samples[split]
        for sample, pair in zip(samples, contents.sample_pairs(samples)):
            start, stop = pair["target_regions"]
            assert start <= sample["target_region"] < stop
            seen.add(pair["pair_index"])
        dataset = FetchCarryDataset(root, split, context_regions=4)
        for index, sample in enumerate(dataset.samples):
            pair = dataset.pairs[index]
            assert pair["target_regions"][0] <= sample["target_region"] < pair["target_regions"][1]
            expected = frame_context(arrays, pair["destination_regions"], 4)
            assert np.array_equal(dataset[index].destination_context.features, expected.features)
    assert {first["pair_index"], second["pair_index"]} <= seen

    frame = samples_frame(root)
    shared = frame[frame["episode"] == first["episode"]]
    assert set(shared["pair_index"]) == {first["pair_index"], second["pair_index"]}
    assert len(frame) == sum(len(contents.samples[split]) for split in SPLITS)
    stats = dataset_stats(contents)
    assert sum(s.image_pairs for s in stats.splits) + stats.pairs_without_samples == len(contents.pairs)
    sample = next(
        row
        for row in contents.all_samples()
        if row["episode"] == first["episode"]
        and second["target_regions"][0] <= row["target_region"] < second["target_regions"][1]
    )
    assert render_sample(contents, sample).ndim == 3  # drawn from the second pair's own images
