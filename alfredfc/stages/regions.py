"""The detect and label stages of one chunk: its episodes extracted (in threads), both frames of each pair through
the region source (``alfredfc.region_sources``: its detections, or the oracle's boxes through its box head), each
region's IoU with its frame's ground-truth box; the rows, the pairs' fields and the masked destination frames go
to the chunk store."""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from functools import partial

import cv2
import numpy as np

from alfredfc.alfred.frames import frame_path
from alfredfc.alfred.walk import EpisodeScan
from alfredfc.boxes import box_iou
from alfredfc.dataset.format import FRAMES, REGIONS
from alfredfc.recipe.build import MaskConfig, RegionsConfig
from alfredfc.region_sources import RegionSource
from alfredfc.stages.chunks import ChunkStore
from alfredfc.stages.extract import ExtractedPair, extract_or_reject
from alfredfc.stages.features import oracle_regions, region_features


def make_chunk(
    store: ChunkStore,
    index: int,
    scans: Sequence[EpisodeScan],
    detector: RegionSource,
    mask: MaskConfig,
    regions_config: RegionsConfig,
    seconds: dict,
    pool: ThreadPoolExecutor,
) -> None:
    """Chunk ``index`` of ``scans`` into ``store``; the wall seconds of extract and detect are added to ``seconds``."""
    started = time.perf_counter()
    extracted, entries = [], []
    type_masks = detector.type_masks if mask.source == "detector" else None
    extract = partial(
        extract_or_reject, mask=mask, regions=regions_config, class_names=detector.class_names, type_masks=type_masks
    )
    for result in pool.map(extract, scans):
        if isinstance(result, ExtractedPair):
            extracted.append(result)
        else:
            entries.append({"reject": result})
    seconds["extract"] += time.perf_counter() - started

    started = time.perf_counter()
    frames = [image for pair in extracted for image in (pair.target, pair.destination)]
    if regions_config.oracle:
        boxes = [b for pair in extracted for b, _, _ in pair.oracle_boxes]
        classes = [c for pair in extracted for _, c, _ in pair.oracle_boxes]
        types = [t for pair in extracted for _, _, t in pair.oracle_boxes]
        if regions_config.features == "fc6":
            regions = detector.regions_for_boxes(frames, boxes, classes) if frames else []
        else:  # the features are replaced below: no box head to run
            regions = [oracle_regions(*item) for item in zip(frames, boxes, classes)]
    else:
        regions = detector.detect(frames) if frames else []
        types = [[detector.class_names[c] for c in frame.classes] for frame in regions]
    keys = [f"{pair.scan.episode_id} {pair.scan.placement} {frame}" for pair in extracted for frame in FRAMES]
    regions = [region_features(r, t, regions_config, key) for r, t, key in zip(regions, types, keys)]
    seconds["detect"] += time.perf_counter() - started

    arrays = {name: [] for name in REGIONS if name != "pair_index"}  # pair_index: set when assembled
    arrays["slot"] = []
    for slot, pair in enumerate(extracted):
        scan = pair.scan
        target_regions, destination_regions = regions[2 * slot], regions[2 * slot + 1]
        for frame, frame_regions, truth in (
            (FRAMES.index("target"), target_regions, scan.pair.target_box),
            (FRAMES.index("destination"), destination_regions, pair.destination_box),
        ):
            n = len(frame_regions.boxes)
            arrays["features"].append(frame_regions.features)
            arrays["boxes"].append(frame_regions.boxes)
            arrays["geometry"].append(frame_regions.geometry)
            arrays["scores"].append(frame_regions.scores)
            arrays["classes"].append(frame_regions.classes)
            arrays["frame"].append(np.full(n, frame, np.uint8))
            arrays["iou"].append(box_iou(frame_regions.boxes, np.asarray([truth], np.float32))[:, 0].astype(np.float32))
            arrays["slot"].append(np.full(n, slot, np.int32))
        store.write_destination(index, slot, _encode_png(pair.destination))
        entries.append(_pair_entry(scan, pair, len(target_regions.boxes), len(destination_regions.boxes), slot))
    store.write(index, arrays, entries)


def _encode_png(image_rgb: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("cv2 could not encode a PNG")
    return data.tobytes()


def _pair_entry(scan: EpisodeScan, extracted: ExtractedPair, n_target: int, n_destination: int, slot: int) -> dict:
    pair = scan.pair
    referents = {} if extracted.referent_boxes is None else {"referent_boxes": extracted.referent_boxes}
    return {
        "slot": slot,
        "episode": scan.episode_id,
        "placement": scan.placement,
        "alfred_split": scan.alfred_split,
        "scene": pair.episode.scene,
        "object_type": pair.object_type,
        "receptacle_type": pair.receptacle_type,
        "target_image": pair.target_image,
        "destination_image": pair.destination_image,
        "target_source": str(frame_path(pair.episode, pair.target_image_index)),
        "target_box": [float(v) for v in pair.target_box],
        "destination_box": [float(v) for v in extracted.destination_box],
        "mask_method": extracted.mask_method,
        "mask_confidence": extracted.mask_confidence,
        "mask_uncertain": extracted.mask_uncertain,
        "instructions": [{"repeat_idx": a.repeat_idx, "text": a.task_desc} for a in pair.episode.annotations],
        "n_target_regions": n_target,
        "n_destination_regions": n_destination,
        **referents,
    }
