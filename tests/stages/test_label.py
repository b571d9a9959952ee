"""Region labels: IoU under the records.py box convention and the 0.7 / 0.3 thresholds."""

import numpy as np
import pytest

from alfredfc.boxes import box_iou
from alfredfc.stages.label import region_labels


def test_box_iou_uses_exclusive_corners():
    truth = np.array([[10, 10, 20, 20]])  # 10x10 = 100 pixels
    boxes = np.array(
        [
            [10, 10, 20, 20],  # identical
            [15, 10, 25, 20],  # half overlap: 50 / 150
            [20, 10, 30, 20],  # touching edge: no shared pixel
            [0, 0, 40, 40],  # contains it: 100 / 1600
            [12, 12, 12, 18],  # zero width
        ]
    )
    np.testing.assert_allclose(box_iou(boxes, truth)[:, 0], [1.0, 1 / 3, 0.0, 100 / 1600, 0.0])


def test_box_iou_matches_pixel_masks():
    rng = np.random.default_rng(0)
    corners = np.sort(rng.integers(0, 60, size=(30, 2, 2)), axis=1)  # [n, (min, max), (x, y)]
    boxes = np.concatenate([corners[:, 0], corners[:, 1]], axis=1)
    iou = box_iou(boxes, boxes)
    for i, j in [(0, 1), (2, 3), (4, 4), (5, 9)]:
        masks = []
        for x1, y1, x2, y2 in (boxes[i], boxes[j]):
            mask = np.zeros((60, 60), bool)
            mask[y1:y2, x1:x2] = True
            masks.append(mask)
        union = (masks[0] | masks[1]).sum()
        expected = (masks[0] & masks[1]).sum() / union if union else 0.0
        assert iou[i, j] == pytest.approx(expected)
    assert iou.shape == (30, 30)


def test_box_iou_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"\[n, 4\]"):
        box_iou(np.zeros((3, 5)), np.zeros((1, 4)))


def test_region_labels_thresholds_are_inclusive():
    ious = np.array([0.0, 0.3, 0.30001, 0.5, 0.69999, 0.7, 1.0])
    np.testing.assert_array_equal(region_labels(ious), [0, 0, -1, -1, -1, 1, 1])
    assert region_labels(ious).dtype == np.int8
    np.testing.assert_array_equal(region_labels(ious, positive=0.5, negative=0.1), [0, -1, -1, 1, 1, 1, 1])
    with pytest.raises(ValueError, match="below"):
        region_labels(ious, positive=0.3, negative=0.3)
