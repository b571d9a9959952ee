"""Detect-stage speed against the bare model forward and a naive torchvision loop, on the same frames, one run.

naive:  the same torchvision model and weights in the default memory format, one image at a time under
        torch.no_grad(), ``model([image])`` for the detections, then a second transform + backbone pass to
        pool the detected boxes through fc6 (the obvious way to get features).
bare:   the same plain model, ``model(batch)`` under inference mode with the stage's settings (detections only,
        no features, BatchNorm not folded, default memory format).
stage:  ``RegionDetector.detect`` (one backbone pass, batched, features pooled from the same FPN maps).
amp:    the stage with ``amp = true`` (``--amp`` only).
backend: the stage with ``backend = NAME`` (``--backend NAME``, e.g. openvino-int8; implies ``--amp``).

With ``--backend`` the script holds the backend against the float32 stage on the same frames: the share of the
stage's detections that a backend detection of the same class overlaps at IoU >= 0.5, the ground-truth recall at
IoU >= 0.7 of both (any class, as the build's labels), and the relative error of the fc6 features of the stage's
own boxes (both pooled from each one's FPN maps); its ``summary:`` line is ``<backend> <ratio>x float32, <share>%
matched``. Ground truth needs ``--alfred-root`` (a root with replay masks, e.g. a demo's): frames are then spread
over its replayed frames and its int8 calibration frames are the build's (``calibration_frames``); without it the
frames are the rendered rectangles below, their rectangles the ground truth, calibrated on other renders.

The naive loop runs at ``--naive-min-size`` / ``--naive-proposals`` (torchvision's defaults 800 / 1000), in
float32; when these equal the stage's, the outputs must agree and the script says whether they do. ``--amp`` also
times the stage with its backbone + FPN under autocast (bfloat16 on the CPU) and reports how many naive detections
it still finds (same class, IoU >= 0.5): bfloat16 rounding moves scores past ties, so it is not held to agreement.
Frames are rendered 300x300 RGB (ALFRED's frame size). Without ``--weights`` the detector is random-init (seeded):
fine for timing, the detections mean nothing. Example: python bench/bench_detect.py --frames 8 --min-size 300
--proposals 300

Agreement is checked as region sets, not by list position: float rounding differs between the two memory
layouts and batch sizes, so regions whose scores tie within 1e-4 may swap places, win NMS in turn or fall either
side of the top-K cut. A naive region's counterpart is the stage region of its class whose score is within 1e-5
(the same detection, up to rounding); the region is decisive when no other score of either run lies within 1e-4
of its own, nor a full list's cut. The stage must return every decisive region, its counterpart at IoU >= 0.99, with
boxes within 0.05 px and features within 1e-4 of their scale. Ties the outputs cannot show (proposals at the
RPN's top-n cut, NMS chains through a tied box) can still swap a decisive region, and torchvision's own loop does
that too under another float rounding: the script measures this rounding floor by running the naive loop once more
with only the backbone's memory format changed. The outputs agree to float rounding when the stage's misses that
the floor does not share are no more than the floor's own (it lists the first misses of each).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.nn import functional as F
from torchvision.models.detection.transform import resize_boxes
from torchvision.ops import box_iou

from alfredfc.boxes import box_geometry
from alfredfc.dataset.items import FrameRegions
from alfredfc.detector.model import load_detector
from alfredfc.detector.runtime import CalibrationFrames, calibration_frames
from alfredfc.recipe.detector import BACKENDS, DetectorConfig


def synthetic_frames(count: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(count):
        frame = np.full((300, 300, 3), rng.integers(40, 200, 3), dtype=np.uint8)
        for x, y, w, h in rng.integers([0, 0, 15, 15], [250, 250, 90, 90], size=(6, 4)):
            cv2.rectangle(frame, (int(x), int(y)), (int(x + w), int(y + h)), rng.integers(0, 255, 3).tolist(), -1)
        frames.append(frame)
    return frames


def synthetic_truth(count: int, seed: int) -> list[np.ndarray]:
    """The rectangles of ``synthetic_frames(count, seed)`` as frame boxes (x2/y2 exclusive), the later ones on top."""
    rng = np.random.default_rng(seed)
    truths = []
    for _ in range(count):
        rng.integers(40, 200, 3)
        rects = rng.integers([0, 0, 15, 15], [250, 250, 90, 90], size=(6, 4))
        for _ in rects:
            rng.integers(0, 255, 3)
        truths.append(np.array([[x, y, min(x + w + 1, 300), min(y + h + 1, 300)] for x, y, w, h in rects], np.float32))
    return truths


def root_frames(root: Path, count: int) -> tuple[list[np.ndarray], list[np.ndarray], list]:
    """``count`` replayed frames spread over a root, the boxes of their visible objects (every type: recall is
    class-blind, as the build's labels), and the root's usable scans."""
    from alfredfc.alfred.frames import load_frame
    from alfredfc.alfred.replay import read_instance_mask
    from alfredfc.detector.dataset import detection_frames, usable_scans
    from alfredfc.stages.oracle import ReplayFiles, visible_objects

    scans = usable_scans(root, ("train", "valid_seen", "valid_unseen"), ("pick_and_place_simple",))
    listed = detection_frames(scans, frame_stride=1)
    picked = [listed[int(i)] for i in np.unique(np.linspace(0, len(listed) - 1, count).round())]
    replays = [ReplayFiles(read_instance_mask(f.mask_path), f.replay.color_to_object_id) for f in picked]
    truths = [visible_objects(replay, None, 16, ())[0] for replay in replays]
    return [load_frame(f.image_path) for f in picked], truths, scans


def recall(regions: list[FrameRegions], truths: list[np.ndarray], threshold: float = 0.7) -> float:
    """Share of the ground-truth boxes that some region overlaps at IoU >= threshold (any class)."""
    found = total = 0
    for r, t in zip(regions, truths):
        total += len(t)
        if len(t) and len(r.boxes):
            found += int((box_iou(torch.from_numpy(t), torch.from_numpy(r.boxes)).max(dim=1).values >= threshold).sum())
    return found / max(total, 1)


def feature_error(detector, reference: list[FrameRegions], frames: list[np.ndarray]) -> float:
    """||F - F_ref|| / ||F_ref|| over the fc6 features of the reference's boxes, pooled by ``detector``."""
    pooled = detector.regions_for_boxes(frames, [r.boxes for r in reference], [r.classes for r in reference])
    diff = sum(float(np.square(p.features - r.features).sum()) for p, r in zip(pooled, reference))
    scale = sum(float(np.square(r.features).sum()) for r in reference)
    return (diff / max(scale, 1e-30)) ** 0.5


def to_tensor(frame: np.ndarray, device: torch.device) -> torch.Tensor:
    return torch.from_numpy(frame).to(device).permute(2, 0, 1).float() / 255.0


def model_device(model) -> torch.device:
    return next(model.parameters()).device


def naive_loop(model, frames: list[np.ndarray]) -> list[FrameRegions]:
    results = []
    device = model_device(model)
    with torch.no_grad():
        for frame in frames:
            image = to_tensor(frame, device)
            detection = model([image])[0]
            image_list, _ = model.transform([image])  # second pass, for the features
            features = model.backbone(image_list.tensors)
            boxes = resize_boxes(detection["boxes"], list(frame.shape[:2]), list(image_list.image_sizes[0]))
            pooled = model.roi_heads.box_roi_pool(features, [boxes], image_list.image_sizes)
            vectors = F.relu(model.roi_heads.box_head.fc6(pooled.flatten(1)))
            boxes, scores, labels = (detection[key].cpu().numpy() for key in ("boxes", "scores", "labels"))
            results.append(
                FrameRegions(
                    boxes, scores, labels, vectors.cpu().numpy(), box_geometry(boxes, frame.shape[1], frame.shape[0])
                )
            )
    return results


class RoundedMaps(torch.nn.Module):
    """A float32 backbone + FPN whose output maps are rounded to bfloat16, nothing computed in bfloat16: the
    smallest change any bfloat16 trunk makes, so the agreement it leaves is the floor of what one can reach."""

    def __init__(self, backbone: torch.nn.Module):
        super().__init__()
        self.backbone = backbone

    def forward(self, batch: torch.Tensor):
        return {name: maps.bfloat16().float() for name, maps in self.backbone(batch).items()}


def rounded_maps_stage(config: DetectorConfig):
    """The float32 stage with RoundedMaps in place of its backbone + FPN."""
    detector = load_detector(config)
    detector._backbone_net = RoundedMaps(detector._backbone_net)
    return detector


def plain_torchvision_model(config: DetectorConfig):
    """The same torchvision model and weights as a user would run it (``RegionDetector.model`` is left as loaded)."""
    return load_detector(config).model


def channels_last_copy(model):
    """The same model with its backbone in channels_last: torchvision's own outputs under another float rounding."""
    twin = copy.deepcopy(model)
    twin.backbone.to(memory_format=torch.channels_last)
    return twin


def bare_forward(model, frames: list[np.ndarray], batch_size: int) -> None:
    device = model_device(model)
    with torch.inference_mode():
        for start in range(0, len(frames), batch_size):
            model([to_tensor(frame, device) for frame in frames[start : start + batch_size]])
    if device.type == "cuda":
        torch.cuda.synchronize(device)  # the other runs end in .cpu(), which waits for the GPU


SCORE_TIE = 1e-4
SAME_SCORE = 1e-5  # one detection's score in the two runs differs by float rounding only


def match_regions(stage: FrameRegions, naive: FrameRegions) -> dict[int, int]:
    """Naive index -> stage index, one to one, same class and IoU >= 0.99, greedy in naive score order."""
    if not len(stage.scores) or not len(naive.scores):
        return {}
    iou = box_iou(torch.from_numpy(naive.boxes), torch.from_numpy(stage.boxes)).numpy()
    iou[naive.classes[:, None] != stage.classes[None, :]] = 0.0
    matches: dict[int, int] = {}
    for i in np.argsort(-naive.scores, kind="stable"):
        free = [j for j in np.argsort(-iou[i], kind="stable") if iou[i, j] >= 0.99 and j not in matches.values()]
        if free:
            matches[int(i)] = int(free[0])
    return matches


def is_decisive(i: int, j: int | None, stage: FrameRegions, naive: FrameRegions, max_regions: int) -> bool:
    """No other score of either run within SCORE_TIE of naive region i's, nor a full list's cut."""
    score = naive.scores[i]
    others = np.concatenate([np.delete(naive.scores, i), stage.scores if j is None else np.delete(stage.scores, j)])
    near_cut = any(len(r.scores) == max_regions and score - r.scores.min() <= SCORE_TIE for r in (stage, naive))
    return not near_cut and not (np.abs(others - score) <= SCORE_TIE).any()


def agreement(stage: list[FrameRegions], naive: list[FrameRegions], max_regions: int) -> tuple[int, set, str]:
    """Decisive naive regions found by the stage (boxes within 0.05 px, features within 1e-4 of their scale).

    Returns (decisive count, the (frame, naive index) of those not found, details).
    """
    decisive = found = matched = 0
    box = feature = 0.0
    missing: list[str] = []
    missed: set[tuple[int, int]] = set()
    scale = max(np.abs(b.features).max(initial=0.0) for b in naive)
    for frame, (a, b) in enumerate(zip(stage, naive)):
        matched += len(match_regions(a, b))
        for i in range(len(b.scores)):
            gap = np.where(a.classes == b.classes[i], np.abs(a.scores - b.scores[i]), np.inf)
            j = int(np.argmin(gap)) if len(gap) and gap.min() <= SAME_SCORE else None  # the same detection
            if not is_decisive(i, j, a, b, max_regions):
                continue
            decisive += 1
            iou = (
                0.0
                if j is None
                else float(box_iou(torch.from_numpy(b.boxes[i : i + 1]), torch.from_numpy(a.boxes[j : j + 1]))[0, 0])
            )
            if iou < 0.99:
                missed.add((frame, i))
                missing.append(
                    f"score {b.scores[i]:.4f}, "
                    + ("no stage region of that class and score" if j is None else f"the stage's box at IoU {iou:.3f}")
                )
                continue
            box_diff = float(np.abs(a.boxes[j] - b.boxes[i]).max())
            feature_diff = float(np.abs(a.features[j] - b.features[i]).max()) / max(scale, 1e-12)
            if box_diff >= 0.05 or feature_diff >= 1e-4:
                missed.add((frame, i))
                missing.append(f"score {b.scores[i]:.4f}, box diff {box_diff:.1e} px, feature diff {feature_diff:.1e}")
                continue
            found += 1
            box, feature = max(box, box_diff), max(feature, feature_diff)
    total = sum(len(b.scores) for b in naive)
    details = (
        f"on them max box diff {box:.1e} px, max feature diff {feature:.1e} of the feature scale {scale:.1f}; "
        f"all regions matched {matched}/{total}" + "".join(f"\n  not found: {m}" for m in missing[:5])
    )
    return decisive, missed, details


def matched_fraction(stage: list[FrameRegions], naive: list[FrameRegions]) -> float:
    """Share of naive detections that a stage detection of the same class overlaps at IoU >= 0.5."""
    matched = total = 0
    for a, b in zip(stage, naive):
        total += len(b.scores)
        if len(a.scores) and len(b.scores):
            iou = box_iou(torch.from_numpy(b.boxes), torch.from_numpy(a.boxes)).numpy()
            iou[b.classes[:, None] != a.classes[None, :]] = 0.0
            matched += int((iou.max(axis=1) >= 0.5).sum())
    return matched / max(total, 1)


def timed(function) -> tuple[float, object]:
    start = time.perf_counter()
    result = function()
    return time.perf_counter() - start, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--min-size", type=int, default=800)
    parser.add_argument("--max-size", type=int, default=1333)
    parser.add_argument("--proposals", type=int, default=1000, help="stage rpn_post_nms_top_n")
    parser.add_argument("--max-regions", type=int, default=100)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--naive-min-size", type=int, default=800)
    parser.add_argument("--naive-proposals", type=int, default=1000)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--repeats", type=int, default=1, help="timings are the best of this many rounds")
    parser.add_argument("--weights", type=Path, default=None)
    parser.add_argument("--classes", type=Path, default=None)
    parser.add_argument("--backbone", default="resnet50", help="must match --weights (resnet50 | resnet34 | resnet18)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument(
        "--amp",
        action="store_true",
        help="also time the stage with its backbone + FPN under autocast (bfloat16 on cpu)",
    )
    parser.add_argument(
        "--backend",
        choices=[b for b in BACKENDS if b != "torch"],
        default=None,
        help="also time the stage on this backend and hold it against the float32 stage",
    )
    parser.add_argument(
        "--alfred-root",
        type=Path,
        default=None,
        help="take the frames and their ground truth from this root's replayed frames",
    )
    parser.add_argument("--score-threshold", type=float, default=0.05)
    parser.add_argument("--calibration-frames", type=int, default=32)
    parser.add_argument("--skip-naive", action="store_true", help="leave out the naive loop and the bare forward")
    parser.add_argument(
        "--floor",
        action="store_true",
        help="with --backend: also the float32 stage with only its FPN maps rounded to bfloat16 (agreement floor)",
    )
    args = parser.parse_args()
    args.amp = args.amp or args.backend is not None

    torch.set_num_threads(args.threads)
    config = DetectorConfig(
        weights=args.weights,
        classes=args.classes,
        random_init=args.weights is None,
        min_size=args.min_size,
        max_size=args.max_size,
        max_regions=args.max_regions,
        rpn_post_nms_top_n=args.proposals,
        batch_size=args.batch_size,
        device=args.device,
        backbone=args.backbone,
        score_threshold=args.score_threshold,
        calibration_frames=args.calibration_frames,
    )
    detector = load_detector(config)
    mixed = load_detector(dataclasses.replace(config, amp=True)) if args.amp else None
    if args.alfred_root is not None:
        frames, truths, scans = root_frames(args.alfred_root, args.frames)
        calibration = calibration_frames(scans, args.calibration_frames)
    else:
        frames, truths = synthetic_frames(args.frames, seed=0), synthetic_truth(args.frames, seed=0)
        renders = synthetic_frames(args.calibration_frames, seed=1)
        calibration = CalibrationFrames(tuple(renders), "", f"{len(renders)} rendered frames (seed 1)")
    backend = None
    if args.backend is not None:
        started = time.perf_counter()
        backend = load_detector(dataclasses.replace(config, backend=args.backend), calibration)
        print(
            f"{args.backend}: converted{' and quantised' if 'int8' in args.backend else ''} in "
            f"{time.perf_counter() - started:.1f} s ({calibration.description})"
        )
    naive_config = dataclasses.replace(
        config,
        min_size=args.naive_min_size,
        max_size=max(args.max_size, args.naive_min_size),
        rpn_post_nms_top_n=args.naive_proposals,
        batch_size=1,
    )
    same_settings = naive_config == dataclasses.replace(config, batch_size=1)
    naive_model = plain_torchvision_model(naive_config)

    runs = (
        {}
        if args.skip_naive
        else {
            "naive": lambda images: naive_loop(naive_model, images),
            "bare": lambda images: bare_forward(detector.model, images, args.batch_size),
        }
    )
    runs["stage"] = detector.detect
    if mixed is not None:
        runs["amp"] = mixed.detect
    if backend is not None:
        runs["backend"] = backend.detect
    floor = rounded_maps_stage(config) if args.floor and backend is not None else None
    if floor is not None:
        runs["floor"] = floor.detect
    for run in runs.values():  # first calls pay one-off allocation costs
        run(frames[:2])
    best, outputs = {name: float("inf") for name in runs}, {}
    for _ in range(args.repeats):  # interleaved, so that a slow spell of the machine hits every run alike
        for name, run in runs.items():
            seconds, outputs[name] = timed(lambda: run(frames))
            best[name] = min(best[name], seconds)
    fps = {name: len(frames) / seconds for name, seconds in best.items()}
    if backend is not None:
        summarise_backend(
            args, fps, outputs, truths, frames, {"stage": detector, "amp": mixed, "floor": floor, "backend": backend}
        )
        return
    naive, stage = outputs["naive"], outputs["stage"]
    card = f" ({torch.cuda.get_device_name(detector.device)})" if detector.device.type == "cuda" else ""
    print(
        f"device {args.device}{card}, torch threads {torch.get_num_threads()}, {args.frames} frames 300x300, "
        f"weights {detector.describe()['weights_source']}"
    )
    print(
        f"stage: min_size {args.min_size}, proposals {args.proposals}, batch {args.batch_size}; "
        f"naive: min_size {args.naive_min_size}, proposals {args.naive_proposals}, batch 1"
        + (f"; amp: the stage with {mixed.describe()['amp']}" if mixed is not None else "")
    )
    for name in runs:
        print(f"{name:6s} {fps[name]:7.2f} frames/s  ({best[name]:.2f} s)")
    print(f"stage / naive speed: {fps['stage'] / fps['naive']:.2f}x")
    print(f"stage overhead over bare forward: {100 * (best['stage'] / best['bare'] - 1):+.1f}%")
    if same_settings:
        decisive, missed, details = agreement(stage, naive, args.max_regions)
        print(f"stage vs naive: {decisive - len(missed)}/{decisive} decisive naive regions found; {details}")
        floor_decisive, floor_missed, floor_details = agreement(
            naive_loop(channels_last_copy(naive_model), frames), naive, args.max_regions
        )
        print(
            f"rounding floor, the naive loop with only the backbone's memory format changed: "
            f"{floor_decisive - len(floor_missed)}/{floor_decisive} found; {floor_details}"
        )
        own = len(missed - floor_missed)  # misses that torchvision's own re-rounding does not share
        verdict = "yes" if own <= len(floor_missed) else "no"
        agree = (
            f"outputs agree to float rounding: {verdict} (stage missed {len(missed)} of {decisive} decisive "
            f"regions, {len(missed) - own} of them also missed by torchvision under a layout change, which "
            f"missed {len(floor_missed)})"
        )
    else:
        agree = f"naive detections matched by the stage (same class, IoU >= 0.5) {matched_fraction(stage, naive):.1%}"
        print(f"settings differ, outputs not expected to agree; {agree}")
    amp = ""
    if mixed is not None:
        amp = (
            f"; amp {fps['amp']:.2f} frames/s, {fps['amp'] / fps['naive']:.2f}x naive, "
            f"{fps['amp'] / fps['stage']:.2f}x stage, naive detections matched (same class, IoU >= 0.5) "
            f"{matched_fraction(outputs['amp'], naive):.1%}"
        )
        print(f"amp / naive speed: {fps['amp'] / fps['naive']:.2f}x, amp / stage: {fps['amp'] / fps['stage']:.2f}x")
    print(
        f"summary: {args.device}{card}, stage {fps['stage']:.2f} frames/s, naive {fps['naive']:.2f}, "
        f"{fps['stage'] / fps['naive']:.2f}x; {agree}{amp}"
    )


def summarise_backend(args, fps, outputs, truths, frames, stages) -> None:
    """The backend against the float32 stage: speed, detections matched, recall at IoU >= 0.7, fc6 error."""
    stage, detector = outputs["stage"], stages["stage"]
    print(
        f"{len(frames)} frames 300x300 ({'from ' + str(args.alfred_root) if args.alfred_root else 'rendered'}), "
        f"{args.backbone} FPN, weights {detector.describe()['weights_source']}, min_size {args.min_size}, "
        f"proposals {args.proposals}, score threshold {args.score_threshold}, torch threads "
        f"{torch.get_num_threads()}"
    )
    rows = [("float32", "stage"), ("bfloat16", "amp"), ("maps rounded", "floor"), (args.backend, "backend")]
    for label, name in rows:
        if name not in fps:
            continue
        regions = outputs[name]
        line = (
            f"{label:14s} {fps[name]:6.3f} frames/s  {fps[name] / fps['stage']:5.2f}x float32  "
            f"detections {sum(len(r.scores) for r in regions)}  recall@0.7 {recall(regions, truths):.1%}"
        )
        if name != "stage":
            line += (
                f"  float32 detections matched {matched_fraction(regions, stage):.1%}  "
                f"fc6 rel. error {feature_error(stages[name], stage, frames):.2e}"
            )
        print(line)
    for name in ("naive", "bare"):
        if name in fps:
            print(f"{name:14s} {fps[name]:6.3f} frames/s  {fps[name] / fps['stage']:5.2f}x float32")
    share = matched_fraction(outputs["backend"], stage)
    print(
        f"recall@0.7 difference {args.backend} - float32: "
        f"{100 * (recall(outputs['backend'], truths) - recall(stage, truths)):+.1f} points "
        f"({sum(len(t) for t in truths)} ground-truth boxes: one is {100 / max(sum(len(t) for t in truths), 1):.1f})"
    )
    print(f"summary: {args.backend} {fps['backend'] / fps['stage']:.2f}x float32, {100 * share:.1f}% matched")


if __name__ == "__main__":
    main()
