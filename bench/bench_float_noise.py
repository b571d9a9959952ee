"""The float noise of the detect stage: how far its float32 outputs lie from the same detector run in float64.

Two float32 runs of one detector (another CPU kind, another batch size, another oneDNN kernel) differ by the order
of their sums; each lies within this script's figures of the float64 result, so two of them lie within twice that.
The test suite's tolerances for features, boxes and scores (tests/helpers.py, used by tests/detector/test_detect.py)
are set from these figures and from the difference it absorbs itself: the stage batched against one frame at a time
(``--batch-size``), where the boxes' own noise moves the pooled features too.
Per frame: fc6 of the stage's own boxes (``regions_for_boxes``) against a float64 copy of the model pooling the same
boxes, as a share of the frame's feature scale (its largest fc6 value), and the largest relative error of one
element (large near zero: why features are compared against their scale); boxes (px) and scores of the float32
torchvision forward against the float64 one. Random-init (seeded) unless ``--weights``. Example: python
bench/bench_float_noise.py --frames 4
"""

from __future__ import annotations

import argparse
import copy
import dataclasses

import numpy as np
import torch
from bench_detect import synthetic_frames
from torch.nn import functional as F

from alfredfc.detector.model import load_detector
from alfredfc.environment import cpu_name
from alfredfc.recipe.detector import DetectorConfig


def float64_features(model, frame: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """ReLU(fc6) of frame boxes through the float64 model: transform, backbone, RoI pooling, fc6."""
    with torch.inference_mode():
        image = torch.from_numpy(frame).permute(2, 0, 1).double() / 255.0
        images, _ = model.transform([image])
        maps = model.backbone(images.tensors)
        scale = images.image_sizes[0][0] / frame.shape[0]
        pooled = model.roi_heads.box_roi_pool(maps, [torch.from_numpy(boxes).double() * scale], images.image_sizes)
        return F.relu(model.roi_heads.box_head.fc6(pooled.flatten(1))).numpy()


def forward_errors(model32, model64, frame: np.ndarray, count: int) -> tuple[float, float]:
    """Largest box (px) and score differences of the first ``count`` detections, float32 against float64."""
    image = torch.from_numpy(frame).permute(2, 0, 1) / 255.0
    with torch.inference_mode():
        a, b = model32([image.float()])[0], model64([image.double()])[0]
    n = min(len(a["boxes"]), len(b["boxes"]), count)
    if not torch.equal(a["labels"][:n], b["labels"][:n]):
        return float("nan"), float("nan")  # a near-tie reordered the detections: no like-for-like pair
    box = float((a["boxes"][:n].double() - b["boxes"][:n]).abs().max())
    return box, float((a["scores"][:n].double() - b["scores"][:n]).abs().max())


def float64_errors(detector, frames: list[np.ndarray], count: int) -> dict[str, float]:
    """Per frame (printed) and worst: fc6 of the stage's boxes, boxes and scores of the forward, against float64."""
    model64 = copy.deepcopy(detector.model).double()
    worst = {"feature": 0.0, "element": 0.0, "box": 0.0, "score": 0.0}
    for i, (frame, regions) in enumerate(zip(frames, detector.detect(frames))):
        given = detector.regions_for_boxes([frame], [regions.boxes], [regions.classes])[0].features
        exact = float64_features(model64, frame, regions.boxes)
        scale, error = float(np.abs(exact).max()), np.abs(given - exact)
        large = np.abs(exact) > 1e-4 * scale
        element = float((error[large] / np.abs(exact[large])).max())
        box, score = forward_errors(detector.model, model64, frame, count)
        print(f"frame {i}: fc6 {error.max() / scale:.2e} of scale {scale:.3g} (one element {element:.2%}), ", end="")
        print(f"boxes {box:.2e} px, scores {score:.2e}")
        for key, value in zip(worst, (error.max() / scale, element, box, score)):
            worst[key] = max(worst[key], value) if np.isfinite(value) else worst[key]
    return worst


def batch_errors(config: DetectorConfig, frames: list[np.ndarray]) -> tuple[float, float, float]:
    """Largest fc6 (of the frame's scale), box (px) and score differences, batched against one frame at a time."""
    batched = load_detector(config).detect(frames)
    alone = load_detector(dataclasses.replace(config, batch_size=1)).detect(frames)
    worst = [0.0, 0.0, 0.0]
    for a, b in zip(batched, alone):
        if not np.array_equal(a.classes, b.classes):
            continue  # a near-tie reordered the detections: no like-for-like pair
        feature = float(np.abs(a.features - b.features).max() / np.abs(b.features).max())
        errors = (feature, float(np.abs(a.boxes - b.boxes).max()), float(np.abs(a.scores - b.scores).max()))
        worst = [max(w, e) for w, e in zip(worst, errors)]
    return worst[0], worst[1], worst[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=4)
    parser.add_argument("--min-size", type=int, default=300)
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--weights", default=None, help="a torchvision Faster R-CNN state dict (default: random-init)")
    args = parser.parse_args()
    config = DetectorConfig(
        random_init=args.weights is None,
        weights=args.weights,
        min_size=args.min_size,
        score_threshold=0.0,
        max_regions=12,
        rpn_post_nms_top_n=100,
        batch_size=args.batch_size,
        seed=7,
    )
    frames = synthetic_frames(args.frames, seed=0)
    worst = float64_errors(load_detector(config), frames, config.max_regions)
    batch = batch_errors(config, frames)
    print(f"cpu: {cpu_name()}, torch {torch.__version__}")
    print(
        f"summary: float32 against float64: fc6 {worst['feature']:.2e} of scale (one element {worst['element']:.1%}),"
        f" boxes {worst['box']:.2e} px, scores {worst['score']:.2e}; batched against one by one: fc6 {batch[0]:.2e}"
        f" of scale, boxes {batch[1]:.2e} px, scores {batch[2]:.2e}"
    )


if __name__ == "__main__":
    main()
