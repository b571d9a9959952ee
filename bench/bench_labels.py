"""Two builds of one root, region by region: what a detector backend changes in what the samples are made of.

For each build: its regions' labels (positive: IoU with the frame's ground truth >= the recipe's positive_iou,
negative: <= negative_iou, unused between) and its samples per split. Then, over the frames both builds hold (pairs
joined by (episode, placement), frame 0 target / 1 destination): the share of the first build's regions that the
second has a region for (same class, IoU >= 0.5) with the same label, and the frames that agree on having a
positive (the samples need one). Example, a float32 build against one with ``--set
detector.backend=openvino-bf16``: python bench/bench_labels.py b20-float32 b20-openvino-bf16
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from torchvision.ops import box_iou

from alfredfc.dataset.format import SPLITS, load_contents, load_region_array


def labelled_regions(out: Path) -> tuple[dict, Counter, dict[str, int], str]:
    """(key, frame) -> (boxes, classes, labels) of one build, its label counts, samples per split, its backend."""
    contents = load_contents(out)
    samples = contents.manifest["recipe"]["samples"]
    positive, negative = samples["positive_iou"], samples["negative_iou"]
    arrays = {name: np.asarray(load_region_array(out, name)) for name in ("boxes", "classes", "iou", "frame")}
    pair_of_row = np.asarray(load_region_array(out, "pair_index"))
    labels = np.where(arrays["iou"] >= positive, "positive", np.where(arrays["iou"] <= negative, "negative", "unused"))
    keys = {pair["pair_index"]: (pair["episode"], pair.get("placement", 0)) for pair in contents.pairs}
    frames = {}
    for index, key in keys.items():
        for frame in (0, 1):
            rows = (pair_of_row == index) & (arrays["frame"] == frame)
            frames[key, frame] = (arrays["boxes"][rows], arrays["classes"][rows], labels[rows])
    backend = contents.manifest["detector"].get("backend", "torch")
    return frames, Counter(labels.tolist()), {split: len(contents.samples[split]) for split in SPLITS}, backend


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", type=Path, help="the reference build (e.g. float32)")
    parser.add_argument("second", type=Path, help="the build held against it")
    args = parser.parse_args()
    first, second = labelled_regions(args.first), labelled_regions(args.second)
    for out, (_, counts, samples, backend) in zip((args.first, args.second), (first, second)):
        print(
            f"{out}: backend {backend}, regions positive / negative / unused "
            f"{counts['positive']} / {counts['negative']} / {counts['unused']}, samples "
            + " / ".join(f"{split} {samples[split]}" for split in SPLITS)
        )
    same = total = frames = agree = 0
    for key, (boxes, classes, labels) in first[0].items():
        if key not in second[0]:
            continue
        other_boxes, other_classes, other_labels = second[0][key]
        frames += 1
        agree += ("positive" in labels) == ("positive" in other_labels)
        total += len(boxes)
        if len(boxes) and len(other_boxes):
            iou = box_iou(torch.from_numpy(boxes), torch.from_numpy(other_boxes)).numpy()
            iou[(classes[:, None] != other_classes[None, :]) | (labels[:, None] != other_labels[None, :])] = 0.0
            same += int((iou.max(axis=1) >= 0.5).sum())
    print(
        f"summary: {same / max(total, 1):.1%} of {total} regions with a same-class, same-label counterpart at "
        f"IoU >= 0.5; {agree} of {frames} frames agree on having a positive"
    )


if __name__ == "__main__":
    main()
