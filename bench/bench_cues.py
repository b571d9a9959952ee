"""What the box geometry alone says about a build's candidates (issue 35): per frame, how far a clear miss's box area
is from the true region's (the cue that lets a blind model reject a region negative without vision), for a
clear miss drawn at random as the sampler draws it and for the nearest one in area; and the mean box area of the
test candidates per sample kind. Prints one line per frame and kind, then the summary."""

import argparse
from pathlib import Path

import numpy as np

from alfredfc.boxes import GEOMETRY_DIM
from alfredfc.dataset.format import PAIRS, load_region_array
from alfredfc.dataset.io import read_jsonl

AREA = GEOMETRY_DIM - 1  # wh / (WH), the last entry of box_geometry
TWICE = np.log(2.0)


def area_ratios(data: Path, frame: str) -> tuple[np.ndarray, np.ndarray, float]:
    """|log area ratio| of every clear miss (IoU <= 0.3) to its frame's true region, the smallest one per frame,
    and the mean clear misses per frame, over the pairs whose frame has a true region (IoU >= 0.7)."""
    area, iou = load_region_array(data, "geometry")[:, AREA], load_region_array(data, "iou")
    every, nearest, misses = [], [], []
    for pair in read_jsonl(data / PAIRS):
        start, stop = pair[f"{frame}_regions"]
        if not (iou[start:stop] >= 0.7).any():
            continue
        truth = area[start + int(np.argmax(iou[start:stop]))]
        ratios = np.abs(np.log(area[start:stop][iou[start:stop] <= 0.3] / truth))
        misses.append(len(ratios))
        every += list(ratios)
        nearest += [ratios.min()] if len(ratios) else []
    return np.array(every), np.array(nearest), float(np.mean(misses))


def kind_areas(data: Path) -> dict[tuple[str, str], float]:
    """The mean box area of the test split's target and destination candidates per sample kind."""
    area, groups = load_region_array(data, "geometry")[:, AREA], {}
    for sample in read_jsonl(data / "samples" / "test.jsonl"):
        for frame in ("target", "destination"):
            groups.setdefault((frame, sample["negative_kind"]), []).append(area[sample[f"{frame}_region"]])
    return {key: float(np.mean(values)) for key, values in sorted(groups.items())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("data", type=Path, help="a build (alfredfc build / demo output)")
    args = parser.parse_args()
    within = {}
    for frame in ("target", "destination"):
        every, nearest, misses = area_ratios(args.data, frame)
        within[frame] = float(np.mean(every < TWICE))
        print(
            f"{frame}: clear misses per frame {misses:.1f}; a random one within 2x of the true box's area "
            f"{100 * within[frame]:.0f}% (median ratio {np.exp(np.median(every)):.1f}x), the nearest "
            f"{100 * np.mean(nearest < TWICE):.0f}% (median {np.exp(np.median(nearest)):.1f}x)"
        )
    for (frame, kind), mean in kind_areas(args.data).items():
        print(f"test {frame} candidates of kind {kind}: mean box area {mean:.3f} of the frame")
    print(
        f"summary: random clear miss within 2x area: target {100 * within['target']:.0f}%, "
        f"destination {100 * within['destination']:.0f}%"
    )


if __name__ == "__main__":
    main()
