"""The runtime detector backends (ONNX Runtime, OpenVINO) against the torch stage, on a tiny seeded random-init
detector (no downloads). Each skips where its runtime is not installed (``pip install '.[cpu-fast]'``; ``.[dev]``
has them)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from helpers import build_args
from torchvision.ops import box_iou

from alfredfc.cli import main
from alfredfc.detector.model import load_detector
from alfredfc.detector.onnxruntime import MODEL as ONNX_MODEL
from alfredfc.detector.onnxruntime import OnnxRuntimeTrunk
from alfredfc.detector.openvino import XML
from alfredfc.detector.runtime import CalibrationFrames, require
from alfredfc.errors import RecipeError
from alfredfc.recipe import parse_section
from alfredfc.recipe.detector import DetectorConfig

CONFIG = DetectorConfig(
    random_init=True,
    backbone="resnet18",
    min_size=128,
    max_size=128,
    score_threshold=0.0,
    max_regions=12,
    rpn_post_nms_top_n=50,
    batch_size=2,
    seed=7,
)


def rendered_frames(count: int, seed: int) -> list[np.ndarray]:
    """Flat-coloured 300x300 RGB frames with a few filled rectangles."""
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(count):
        frame = np.full((300, 300, 3), rng.integers(40, 200, 3), dtype=np.uint8)
        for x, y, w, h in rng.integers([0, 0, 20, 20], [240, 240, 60, 60], size=(4, 4)):
            frame[y : y + h, x : x + w] = rng.integers(0, 255, 3)
        frames.append(frame)
    return frames


CALIBRATION = CalibrationFrames(tuple(rendered_frames(8, seed=1)), "rendered-1", "8 rendered frames")


def relative_error(a, b) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.fixture(scope="module")
def frames():
    return rendered_frames(3, seed=0)


@pytest.fixture(scope="module")
def reference(frames):
    torch_stage = load_detector(CONFIG)
    return torch_stage, torch_stage.detect(frames)


RUNTIME_PACKAGES = {"openvino": ("openvino", "nncf"), "onnxruntime": ("onnxruntime", "onnx")}


def need_runtime(backend: str) -> None:
    for package in RUNTIME_PACKAGES[backend.split("-")[0]]:
        pytest.importorskip(package)


@pytest.mark.slow  # a backend converts (and int8 quantises) a backbone: tens of seconds
@pytest.mark.parametrize(
    ("backend", "tolerance"),
    [("onnxruntime-f32", 1e-4), ("onnxruntime-int8", 0.25), ("openvino-f32", 1e-4), ("openvino-int8", 0.25)],
)
def test_backend_features_agree_with_the_torch_stage(backend, tolerance, frames, reference, tmp_path):
    need_runtime(backend)
    torch_stage, regions = reference
    detector = load_detector(dataclasses.replace(CONFIG, backend=backend), CALIBRATION, tmp_path)
    boxes, classes = [r.boxes for r in regions], [r.classes for r in regions]
    pooled = detector.regions_for_boxes(frames, boxes, classes)
    expected = torch_stage.regions_for_boxes(frames, boxes, classes)
    for a, b in zip(pooled, expected):
        assert a.features.shape == b.features.shape and a.features.dtype == np.float32
        assert relative_error(a.features, b.features) < tolerance
    detected = detector.detect(frames)
    assert [len(r.scores) for r in detected] == [CONFIG.max_regions] * len(frames)
    assert all(np.isfinite(r.features).all() and (r.boxes[:, 2:] <= 300).all() for r in detected)
    described = detector.describe()
    assert described["backend"] == backend and described["backend_precision"] == backend.split("-")[1]
    assert described["calibration"] == ("8 rendered frames" if backend.endswith("int8") else None)
    assert described["backend_runs"] == "backbone + FPN + RPN head convolutions"
    assert described["box_head_precision"] == ("bf16" if described["backend_float_precision"] == "bf16" else "f32")


@pytest.mark.slow  # a backend converts the trunk: tens of seconds
@pytest.mark.parametrize("backend", ["onnxruntime-f32", "openvino-f32"])
def test_float32_runtime_detects_what_the_torch_stage_detects(backend, frames, reference, tmp_path):
    """The runtime's RPN head outputs go through torchvision's proposal steps: in float32 the detections are the
    torch stage's (up to near-ties at a random-init head's cuts; objectness and deltas swapped would keep none)."""
    need_runtime(backend)
    _, regions = reference
    detected = load_detector(dataclasses.replace(CONFIG, backend=backend), None, tmp_path).detect(frames)
    kept = total = 0
    for a, b in zip(detected, regions):
        iou = box_iou(torch.from_numpy(b.boxes), torch.from_numpy(a.boxes)).numpy()
        iou[b.classes[:, None] != a.classes[None, :]] = 0.0
        kept, total = kept + int((iou.max(axis=1) >= 0.99).sum()), total + len(b.boxes)
    assert kept >= 0.8 * total, f"{kept} of {total} torch detections found"


@pytest.mark.slow  # a backend converts (and int8 quantises) a backbone: tens of seconds
@pytest.mark.parametrize("backend", ["onnxruntime-int8", "openvino-int8"])
def test_int8_model_is_cached_under_the_weights_hash(backend, frames, tmp_path, monkeypatch):
    need_runtime(backend)
    config = dataclasses.replace(CONFIG, backend=backend)
    first = load_detector(config, CALIBRATION, tmp_path)
    model_file = {"onnxruntime-int8": ONNX_MODEL, "openvino-int8": XML}[backend]
    cached = list(tmp_path.glob(f"*/{model_file}"))
    assert len(cached) == 1 and len(cached[0].parent.name) == 64
    if backend == "openvino-int8":
        import nncf

        monkeypatch.setattr(nncf, "quantize", lambda *a, **k: pytest.fail("quantised again despite the cache"))
    else:
        monkeypatch.setattr(OnnxRuntimeTrunk, "_quantise", lambda *a: pytest.fail("quantised again"))
    second = load_detector(config, CALIBRATION, tmp_path)
    a, b = first.detect(frames[:1])[0], second.detect(frames[:1])[0]
    assert np.array_equal(a.boxes, b.boxes) and np.array_equal(a.features, b.features)
    monkeypatch.undo()
    other = load_detector(dataclasses.replace(config, seed=8), CALIBRATION, tmp_path)
    assert len(list(tmp_path.glob(f"*/{model_file}"))) == 2 and other.describe()["weights_source"] == "random-init"


@pytest.mark.parametrize("backend", ["onnxruntime-int8", "openvino-int8"])
def test_int8_without_calibration_frames_is_a_recipe_error(backend, tmp_path):
    need_runtime(backend)
    with pytest.raises(RecipeError, match=f"{backend}' needs calibration frames"):
        load_detector(dataclasses.replace(CONFIG, backend=backend), None, tmp_path)


def test_a_missing_runtime_says_what_to_install():
    with pytest.raises(RecipeError, match=r"'openvino-int8' needs no_such_runtime: pip install 'alfredfc\[cpu-fast\]'"):
        require("no_such_runtime", "openvino-int8")


def test_backend_is_checked_by_the_recipe():
    with pytest.raises(ValueError, match="backend must be one of"):
        DetectorConfig(backend="tensorrt")
    with pytest.raises(ValueError, match="runs on the cpu without amp"):
        DetectorConfig(backend="openvino-int8", amp=True)
    assert parse_section(DetectorConfig, {"backend": "openvino-bf16"}, "[detector]").backend == "openvino-bf16"


@pytest.mark.slow  # a backend converts (and int8 quantises) a backbone: tens of seconds
@pytest.mark.parametrize("backend", ["onnxruntime-int8", "openvino-int8"])
def test_int8_build_records_the_backend_and_validates(backend, synth_root, tmp_path):
    need_runtime(backend)
    out = tmp_path / "alfred-fc"
    args = build_args(
        synth_root,
        out,
        "--set",
        f"detector.backend={backend}",
        "--set",
        "detector.calibration_frames=4",
        "--min-size",
        "96",
        "--limit",
        "6",
        "--threads",
        "2",
    )
    assert main(args) == 0
    detector = json.loads((out / "manifest.json").read_text())["detector"]
    assert detector["backend"] == backend and detector["backend_precision"] == "int8"
    assert detector["calibration"].startswith("4 frames: before-grasp and after-place frames of 2 of the 6 usable")
    assert main(["validate", str(out)]) == 0
