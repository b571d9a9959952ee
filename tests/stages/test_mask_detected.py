"""The ``detector`` mask source's choice among a Mask R-CNN's detections of the placed object's type: the one whose
box meets the receptacle's and whose mask overlaps the estimate, the most overlapping first, then the higher score
(the detector's own masks: tests/detector/test_published_detectors.py)."""

from __future__ import annotations

import numpy as np
import pytest

from alfredfc.dataset.items import TypeMasks
from alfredfc.errors import EpisodeError
from alfredfc.stages.mask_detected import detected_mask
from alfredfc.stages.mask_inputs import MaskInputs

SIZE = 300


def region(y1: int, y2: int, x1: int, x2: int) -> np.ndarray:
    mask = np.zeros((SIZE, SIZE), bool)
    mask[y1:y2, x1:x2] = True
    return mask


def inputs() -> MaskInputs:
    frame = np.zeros((SIZE, SIZE, 3), np.uint8)
    return MaskInputs(frame, frame, receptacle_mask=region(200, 250, 50, 250), source="episode")


def detections(*found: tuple[np.ndarray, float]) -> TypeMasks:
    masks = np.array([mask for mask, _ in found], bool).reshape(-1, SIZE, SIZE)
    boxes = [[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1] for ys, xs in (np.nonzero(m) for m in masks)]
    return TypeMasks(np.array(boxes, np.float32).reshape(-1, 4), np.array([s for _, s in found], np.float32), masks)


ESTIMATE = region(150, 210, 100, 150)  # resting on the receptacle
ABOVE = region(100, 160, 100, 150)  # overlaps the estimate, its box ends above the receptacle's
PART = region(150, 210, 100, 130)  # IoU 0.6 with the estimate
WHOLE = region(152, 210, 100, 150)  # IoU 0.97


def test_the_detection_on_the_receptacle_overlapping_the_estimate_most_is_taken_with_its_score():
    mask, confidence = detected_mask(inputs(), ESTIMATE, detections((ABOVE, 0.99), (PART, 0.9), (WHOLE, 0.6)))
    assert np.array_equal(mask, WHOLE) and confidence == pytest.approx(0.6)
    _, confidence = detected_mask(inputs(), ESTIMATE, detections((WHOLE, 0.6), (WHOLE, 0.7)))
    assert confidence == pytest.approx(0.7)  # equal overlap: the higher score


@pytest.mark.parametrize(
    "found",
    [detections(), detections((ABOVE, 0.99)), detections((region(205, 240, 200, 240), 0.99))],
    ids=["none", "off the receptacle", "not on the estimate"],
)
def test_no_agreed_detection_is_a_reject_with_its_reason(found):
    with pytest.raises(EpisodeError, match="detections of the placed object's type meets") as caught:
        detected_mask(inputs(), ESTIMATE, found)
    assert caught.value.reason == "mask_not_detected"


def test_masks_of_another_size_than_the_frame_are_refused():
    found = TypeMasks(np.zeros((1, 4), np.float32), np.ones(1, np.float32), np.zeros((1, 600, 600), bool))
    with pytest.raises(ValueError, match=r"detected masks \(600, 600\), frame \(300, 300\)"):
        detected_mask(inputs(), ESTIMATE, found)
