"""The detect stage on rendered frames with a seeded random-init torchvision Faster R-CNN (no downloads)."""

from __future__ import annotations

import copy
import dataclasses
import hashlib

import cv2
import numpy as np
import pytest
import torch
from helpers import BOX_NOISE_PX, FEATURE_NOISE, SCORE_NOISE
from torch.nn import functional as F

from alfredfc.boxes import box_geometry
from alfredfc.dataset.items import FrameRegions
from alfredfc.detector.model import inference_backbone, load_detector
from alfredfc.detector.weights import DetectorWeightsError, coco_class_names, coco_hub_path
from alfredfc.recipe import RecipeError, parse_section, recipe_dict
from alfredfc.recipe.classes import load_class_names, save_class_names
from alfredfc.recipe.detector import DetectorConfig

CONFIG = DetectorConfig(
    random_init=True,
    min_size=300,
    max_size=1000,
    score_threshold=0.0,
    max_regions=12,
    rpn_post_nms_top_n=100,
    batch_size=2,
    seed=7,
)


def render_frame(seed: int, size: int = 300) -> np.ndarray:
    """A flat-coloured room with a few filled rectangles, RGB uint8."""
    rng = np.random.default_rng(seed)
    frame = np.full((size, size, 3), rng.integers(40, 200, 3), dtype=np.uint8)
    for _ in range(4):
        x1, y1 = rng.integers(0, size - 60, 2)
        x2, y2 = x1 + rng.integers(20, 60), y1 + rng.integers(20, 60)
        cv2.rectangle(frame, (int(x1), int(y1)), (int(x2), int(y2)), tuple(int(c) for c in rng.integers(0, 255, 3)), -1)
    return frame


@pytest.fixture(scope="module")
def detector():
    return load_detector(CONFIG)


@pytest.fixture(scope="module")
def frames():
    return [render_frame(seed) for seed in range(3)]


@pytest.fixture(scope="module")
def regions(detector, frames):
    return detector.detect(frames)


def assert_features_close(actual: np.ndarray, expected: np.ndarray):
    assert actual.shape == expected.shape
    np.testing.assert_allclose(actual, expected, rtol=0, atol=FEATURE_NOISE * float(np.abs(expected).max()))


def assert_same_regions(a: FrameRegions, b: FrameRegions, box_scale: float = 1.0):
    np.testing.assert_allclose(a.boxes * box_scale, b.boxes, rtol=0, atol=BOX_NOISE_PX * box_scale)
    np.testing.assert_allclose(a.scores, b.scores, rtol=0, atol=SCORE_NOISE)
    np.testing.assert_array_equal(a.classes, b.classes)
    assert_features_close(a.features, b.features)


def test_box_geometry_is_the_papers_formula():
    geometry = box_geometry(np.array([[30.0, 60.0, 90.0, 150.0]]), width=300, height=200)
    np.testing.assert_allclose(geometry, [[0.1, 0.3, 0.3, 0.75, 0.2, 0.45, 0.09]], rtol=1e-6)
    assert geometry.dtype == np.float32


@pytest.mark.slow
def test_detect_shapes_dtypes_and_order(regions, frames):
    assert len(regions) == len(frames)
    for frame_regions in regions:
        n = len(frame_regions.scores)
        assert 0 < n <= CONFIG.max_regions
        assert frame_regions.boxes.shape == (n, 4) and frame_regions.boxes.dtype == np.float32
        assert frame_regions.scores.dtype == np.float32
        assert frame_regions.classes.dtype == np.int64 and frame_regions.classes.min() >= 1
        assert frame_regions.features.shape == (n, 1024) and frame_regions.features.dtype == np.float32
        assert frame_regions.features.min() >= 0.0  # ReLU(fc6)
        assert np.all(np.diff(frame_regions.scores) <= 0)
        boxes = frame_regions.boxes
        assert boxes.min() >= 0 and boxes[:, [0, 2]].max() <= 300 and boxes[:, [1, 3]].max() <= 300
        np.testing.assert_array_equal(frame_regions.geometry, box_geometry(boxes, 300, 300))


@pytest.mark.slow
def test_features_equal_independent_pooling_of_the_returned_boxes(detector, frames, regions):
    """A second, separate backbone pass pooling the returned boxes gives the features detect returned."""
    model = detector.model
    with torch.inference_mode():
        image = torch.from_numpy(frames[0]).permute(2, 0, 1).float() / 255.0
        image_list, _ = model.transform([image])
        features = model.backbone(image_list.tensors)
        scale = image_list.image_sizes[0][0] / 300.0
        boxes = torch.from_numpy(regions[0].boxes) * scale
        pooled = model.roi_heads.box_roi_pool(features, [boxes], image_list.image_sizes)
        expected = F.relu(model.roi_heads.box_head.fc6(pooled.flatten(1))).numpy()
    assert_features_close(regions[0].features, expected)


@pytest.mark.slow
def test_the_inference_backbone_folds_every_batch_norm_and_computes_the_same_maps(detector):
    """Folding checked with BatchNorm statistics far from the identity that random init leaves them at."""
    backbone = copy.deepcopy(detector.model.backbone)
    norms = [m for m in backbone.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    assert len(norms) == 53  # ResNet-50: the stem, 3 per bottleneck (16 of them), 4 downsample branches
    generator = torch.Generator().manual_seed(0)
    for norm in norms:
        size = norm.num_features
        norm.running_mean.copy_(torch.randn(size, generator=generator) * 0.1)
        norm.running_var.copy_(torch.rand(size, generator=generator) + 0.5)
        norm.weight.data.copy_(torch.rand(size, generator=generator) + 0.5)
        norm.bias.data.copy_(torch.randn(size, generator=generator) * 0.1)
    folded = inference_backbone(backbone)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in folded.modules())
    assert len([m for m in backbone.modules() if isinstance(m, torch.nn.BatchNorm2d)]) == 53  # the original is kept
    image = torch.rand(1, 3, 96, 96, generator=generator)
    with torch.inference_mode():
        expected, actual = backbone(image), folded(image.contiguous(memory_format=torch.channels_last))
    for name, maps in expected.items():
        torch.testing.assert_close(actual[name], maps, rtol=1e-4, atol=1e-4 * float(maps.abs().max()))


@pytest.mark.slow
def test_batched_equals_one_by_one_and_seeding_is_deterministic(detector, frames, regions):
    single = load_detector(dataclasses.replace(CONFIG, batch_size=1))
    for name, tensor in detector.model.state_dict().items():
        assert torch.equal(tensor, single.model.state_dict()[name]), name
    for batched, alone in zip(regions, single.detect(frames)):
        # the premise of an exact class comparison: no two kept scores within the noise (no order left to chance)
        assert np.diff(np.sort(batched.scores)).min() > 2 * SCORE_NOISE, "the fixture's scores tie within the noise"
        assert_same_regions(batched, alone)


@pytest.mark.slow
def test_boxes_map_back_through_the_resize(detector, frames, regions):
    """A 600 px pixel-doubled frame is resized to exactly the 300 px frame: same regions, boxes doubled."""
    doubled = np.repeat(np.repeat(frames[0], 2, axis=0), 2, axis=1)
    assert_same_regions(regions[0], detector.detect([doubled])[0], box_scale=2.0)

    known = np.array([[20.0, 30.0, 140.5, 210.0], [0.0, 0.0, 300.0, 300.0]], dtype=np.float32)
    small, large = detector.regions_for_boxes([frames[0], doubled], [known, known * 2], [np.array([3, 5])] * 2)
    np.testing.assert_array_equal(small.boxes, known)
    np.testing.assert_array_equal(large.boxes, known * 2)
    np.testing.assert_array_equal(small.scores, [1.0, 1.0])
    np.testing.assert_array_equal(small.classes, [3, 5])
    assert_features_close(small.features, large.features)
    np.testing.assert_allclose(small.geometry, large.geometry, rtol=1e-6)


@pytest.mark.slow
def test_oracle_features_match_detect_at_the_same_boxes(detector, frames, regions):
    oracle = detector.regions_for_boxes(frames, [r.boxes for r in regions], [r.classes for r in regions])
    for detected, given in zip(regions, oracle):
        assert_features_close(detected.features, given.features)


@pytest.mark.slow
def test_oracle_rejects_a_box_outside_the_frame(detector, frames):
    with pytest.raises(ValueError, match="outside the 300x300 frame"):
        detector.regions_for_boxes([frames[0]], [np.array([[10.0, 10.0, 320.0, 50.0]])], [np.array([1])])


def test_missing_weights_error_names_the_path_and_flags(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    expected = tmp_path / "hub" / "checkpoints" / "fasterrcnn_resnet50_fpn_coco-258fb6c6.pth"
    assert coco_hub_path() == expected
    with pytest.raises(DetectorWeightsError) as error:
        load_detector(dataclasses.replace(CONFIG, random_init=False))
    for part in (str(expected), "--detector-weights", "--detector-classes", "--random-init-detector"):
        assert part in str(error.value)
    with pytest.raises(DetectorWeightsError, match="not found"):
        load_detector(dataclasses.replace(CONFIG, random_init=False, weights=tmp_path / "absent.pth"))


@pytest.mark.slow
def test_state_dict_round_trip_with_a_classes_file(detector, frames, regions, tmp_path, monkeypatch):
    weights = tmp_path / "detector.pth"
    torch.save(detector.model.state_dict(), weights)
    classes = tmp_path / "detector.classes.txt"
    save_class_names(classes, detector.class_names)
    assert load_class_names(classes) == detector.class_names == coco_class_names()

    loaded = load_detector(dataclasses.replace(CONFIG, random_init=False, weights=weights, classes=classes))
    assert loaded.describe()["weights_sha256"] == hashlib.sha256(weights.read_bytes()).hexdigest()
    assert loaded.describe()["weights_source"] == "file"
    for original, reloaded in zip(regions, loaded.detect(frames)):
        assert_same_regions(original, reloaded)

    # the classes file is found beside the weights when not named; a wrong class count is refused
    assert (
        load_detector(dataclasses.replace(CONFIG, random_init=False, weights=weights)).class_names == coco_class_names()
    )
    save_class_names(classes, ["__background__", "Apple", "Mug"])
    with pytest.raises(DetectorWeightsError, match="91 classes but the class names list 3"):
        load_detector(dataclasses.replace(CONFIG, random_init=False, weights=weights, classes=classes))

    # the same file in the torch hub cache is taken as torchvision's COCO weights, with its BN eps of 0
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    coco_hub_path().parent.mkdir(parents=True)
    weights.rename(coco_hub_path())
    hub = load_detector(dataclasses.replace(CONFIG, random_init=False))
    assert hub.describe()["weights_source"] == "torch-hub-coco-v1"
    assert hub.describe()["batch_norm_eps"] == 0.0 and hub.class_names == coco_class_names()


def test_class_names_file_must_start_with_background(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("Apple\nMug\n", encoding="utf-8")
    with pytest.raises(DetectorWeightsError, match=str(path)):
        load_class_names(path)


def test_config_recipe_round_trip_and_strict_keys():
    config = dataclasses.replace(CONFIG, random_init=False, weights=None, classes=None)
    recipe = recipe_dict(config)
    assert recipe["weights"] == "" and parse_section(DetectorConfig, recipe, "[detector]") == config
    with pytest.raises(RecipeError, match="unknown key\\(s\\) \\['threads'\\]"):
        parse_section(DetectorConfig, {**recipe, "threads": 2}, "[detector]")
    with pytest.raises(RecipeError, match="min_size must be an integer, got '300'"):
        parse_section(DetectorConfig, {**recipe, "min_size": "300"}, "[detector]")
    with pytest.raises(ValueError, match="max_regions"):
        dataclasses.replace(config, max_regions=0)


def test_amp_key_round_trips_and_is_refused_where_autocast_has_no_dtype():
    recipe = recipe_dict(dataclasses.replace(CONFIG, random_init=False, device="cuda", amp=True))
    assert recipe["amp"] is True and parse_section(DetectorConfig, recipe, "[detector]").amp is True
    assert parse_section(DetectorConfig, {**recipe, "device": "cpu"}, "[detector]").amp is True
    with pytest.raises(RecipeError, match="amp runs on \\['cpu', 'cuda'\\] devices, got device 'meta'"):
        parse_section(DetectorConfig, {**recipe, "device": "meta"}, "[detector]")
    with pytest.raises(ValueError, match="amp must be true or false"):
        dataclasses.replace(CONFIG, amp="yes")
    with pytest.raises(RecipeError, match="amp must be true or false, got 'yes'"):
        parse_section(DetectorConfig, {**recipe, "amp": "yes"}, "[detector]")
    assert parse_section(DetectorConfig, {k: v for k, v in recipe.items() if k != "amp"}, "[detector]").amp is False
    assert load_detector(CONFIG).describe()["amp"] == "off"


def _assert_amp_features_close(exact, mixed, frames):
    """Same boxes through the same float32 heads; bfloat16/float16 maps move features by their rounding only."""
    truth = [np.array([[20.0, 30.0, 120.0, 160.0]], np.float32)] * len(frames)
    classes = [np.array([1])] * len(frames)
    for x, y in zip(exact.regions_for_boxes(frames, truth, classes), mixed.regions_for_boxes(frames, truth, classes)):
        assert y.features.dtype == np.float32 and np.array_equal(x.boxes, y.boxes)
        scale = np.abs(x.features).max()
        assert 0 < np.abs(x.features - y.features).max() <= 0.05 * scale
    assert all(r.features.dtype == np.float32 for r in mixed.detect(frames))


@pytest.mark.slow
def test_amp_on_cpu_runs_the_backbone_in_bfloat16_and_keeps_float32_features():
    frames = [render_frame(seed) for seed in range(2)]
    mixed = load_detector(dataclasses.replace(CONFIG, amp=True))
    assert mixed.describe()["amp"] == "bfloat16 backbone+FPN"
    _assert_amp_features_close(load_detector(CONFIG), mixed, frames)


@pytest.mark.slow
@pytest.mark.skipif(not torch.cuda.is_available(), reason="float16 autocast of the backbone needs CUDA")
def test_amp_on_cuda_gives_float32_features_close_to_float32_run():
    frames = [render_frame(seed) for seed in range(4)]
    mixed = load_detector(dataclasses.replace(CONFIG, device="cuda", amp=True))
    assert mixed.describe()["amp"] == "float16 backbone+FPN"
    _assert_amp_features_close(load_detector(dataclasses.replace(CONFIG, device="cuda")), mixed, frames)
