"""The ALFRED-trained detectors the community publishes (MOCA, E.T., ALFWorld, FILM), loaded from fakes in each
publisher's exact layout: built with torchvision's constructors (``weights=None``, random weights), with the
publisher's anchors and class count, their backbone's frozen BatchNorm (torchvision <= 0.8's FrozenBatchNorm2d: no
``num_batches_tracked``), the key names of the torchvision they trained with (0.4-0.8: ``fpn.inner_blocks.0.weight``,
``rpn.head.conv.weight``, ``mask_head.mask_fcn1.weight``, module version 1) and saved as they saved them
(``torch.save(model.state_dict(), path)``; torch < 1.6's legacy format for MOCA's torch 1.5 and ALFWorld's 1.2)."""

from __future__ import annotations

import collections
import hashlib
import json
import re

import numpy as np
import pytest
import torch
from helpers import build_args
from torchvision.models import resnet50
from torchvision.models.detection import MaskRCNN
from torchvision.models.detection.backbone_utils import _resnet_fpn_extractor
from torchvision.models.detection.rpn import AnchorGenerator, RPNHead
from torchvision.ops.misc import FrozenBatchNorm2d

from alfredfc.alfred.frames import frame_path, load_frame
from alfredfc.alfred.types import OBJECT_TYPES
from alfredfc.alfred.walk import walk_episodes
from alfredfc.cli import main
from alfredfc.detector.model import load_detector
from alfredfc.detector.weights import ANCHOR_LAYOUTS, coco_class_names
from alfredfc.errors import DetectorWeightsError, RecipeError
from alfredfc.recipe.build import MaskConfig, RegionsConfig
from alfredfc.recipe.classes import save_class_names
from alfredfc.recipe.detector import DetectorConfig
from alfredfc.recipe.published import CLASS_PRESETS, COCO_CLASSES, named_types
from alfredfc.stages.extract import ExtractedPair, extract_or_reject
from alfredfc.stages.mask import recorded

# publisher -> (its preset, anchors, torch < 1.6 legacy file format)
PUBLISHERS = {
    "moca": ("moca", "torchvision", True),  # gistvision/moca: torch 1.5.0, torchvision 0.6.0
    "et": ("et", "torchvision", False),  # alexpashevich/E.T.: torch 1.7.1, torchvision 0.8.2
    "alfworld": ("alfworld-objects", "alfworld", True),  # alfworld/alfworld 0.2.2: torch 1.2.0, torchvision 0.4.0
    "film": ("film-receptacles", "alfworld", False),  # soyeonm/FILM: torch 1.6.0
}
ANSWER = 5  # the label the fakes' box predictor is made to answer, so that detections exist with random weights
SMALL = {"min_size": 160, "max_size": 160, "score_threshold": 0.01}


def publisher_model(num_classes: int, anchors: str) -> MaskRCNN:
    """``maskrcnn_resnet50_fpn`` as torchvision <= 0.8 built it (FrozenBatchNorm2d backbone, 3 trainable layers),
    with ALFWorld's ``get_model_instance_segmentation`` anchors and RPN head where ``anchors`` says so."""
    options = {}
    if anchors == "alfworld":
        layout = ANCHOR_LAYOUTS["alfworld"]
        options["rpn_anchor_generator"] = AnchorGenerator(layout.sizes, layout.aspect_ratios)
        options["rpn_head"] = RPNHead(256, layout.per_location())
    torch.manual_seed(0)
    backbone = _resnet_fpn_extractor(resnet50(weights=None, norm_layer=FrozenBatchNorm2d), 3)
    model = MaskRCNN(backbone, num_classes=num_classes, **options)
    with torch.no_grad():  # the box predictor answers ANSWER with a high score for every proposal
        model.roi_heads.box_predictor.cls_score.bias[ANSWER] = 8.0
    return model.eval()


LEGACY_NAMES = (
    (r"^(backbone\.fpn\.(?:inner|layer)_blocks\.\d+)\.0\.", r"\1."),
    (r"^rpn\.head\.conv\.0\.0\.", "rpn.head.conv."),
    (r"^roi_heads\.mask_head\.(\d+)\.0\.", lambda m: f"roi_heads.mask_head.mask_fcn{int(m.group(1)) + 1}."),
)


def legacy_state_dict(model: torch.nn.Module) -> collections.OrderedDict:
    """The state dict under torchvision <= 0.8's key names and module versions (the inverse of torchvision's own
    ``_load_from_state_dict`` upgrades)."""
    state = collections.OrderedDict()
    for key, value in model.state_dict().items():
        for pattern, replacement in LEGACY_NAMES:
            key = re.sub(pattern, replacement, key)
        state[key] = value
    state._metadata = collections.OrderedDict(
        (prefix, {"version": 1}) for prefix in model.state_dict()._metadata
    )  # every module of those versions was version 1
    return state


def save_as_publisher(publisher: str, path, num_classes: int | None = None):
    preset, anchors, legacy = PUBLISHERS[publisher]
    model = publisher_model(num_classes or len(CLASS_PRESETS[preset].names), anchors)
    torch.save(legacy_state_dict(model), path, _use_new_zipfile_serialization=not legacy)
    return model


@pytest.fixture(scope="module")
def fakes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("published")
    models = {}
    for publisher in PUBLISHERS:
        models[publisher] = save_as_publisher(publisher, folder / f"{publisher}.pth")
    return folder, models


def frame(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, (300, 300, 3), dtype=np.uint8)


def test_the_presets_are_the_publishers_lists_with_alfworlds_off_by_one():
    assert coco_class_names() == COCO_CLASSES
    moca = CLASS_PRESETS["moca"].names
    assert len(moca) == 119 and moca[1 : 1 + len(OBJECT_TYPES)] == OBJECT_TYPES
    assert moca[109:] == ("AppleSliced", "ShowerCurtain", "TomatoSliced", "LettuceSliced", "Lamp", "ShowerHead",
                          "EggCracked", "BreadSliced", "PotatoSliced", "Faucet")  # fmt: skip
    assert len(CLASS_PRESETS["et"].names) == 89 and CLASS_PRESETS["et"].names[1:3] == ("AlarmClock", "Apple")
    # ALFWorld trains sorted class k as label k: AlarmClock (k = 0) is background, label 1 is Apple, the last unused
    objects = CLASS_PRESETS["alfworld-objects"].names
    assert len(objects) == 74 and objects[:3] == ("__background__", "Apple", "AppleSliced") and objects[-1] == "N/A"
    assert "AlarmClock" not in named_types(objects) and "Apple" in named_types(objects)
    receptacles = CLASS_PRESETS["alfworld-receptacles"].names
    assert len(receptacles) == 33 and receptacles[1] == "Bathtub" and "ArmChair" not in named_types(receptacles)
    assert CLASS_PRESETS["film-receptacles"].names == receptacles
    assert {"Sofa", "ArmChair", "SinkBasin", "Fridge"} <= named_types(COCO_CLASSES)
    assert not {"Cabinet", "CounterTop", "Drawer", "Shelf"} & named_types(COCO_CLASSES)


@pytest.mark.parametrize("publisher", list(PUBLISHERS))
def test_each_publishers_file_loads_strictly_with_its_layout(fakes, publisher):
    folder, models = fakes
    preset, anchors, _ = PUBLISHERS[publisher]
    config = DetectorConfig(weights=folder / f"{publisher}.pth", classes=preset, **SMALL)
    detector = load_detector(config)
    described = detector.describe()
    assert described["classes_preset"] == preset and described["num_classes"] == len(CLASS_PRESETS[preset].names)
    assert described["layout"] == {
        "model": "Mask R-CNN",
        "anchors": anchors,
        "anchors_per_location": 3 if anchors == "torchvision" else 32,
        "num_classes": len(CLASS_PRESETS[preset].names),
        "frozen_batch_norm": True,
    }
    assert described["batch_norm_eps"] == 0.0  # torchvision <= 0.8's FrozenBatchNorm2d had none
    # every tensor the regions use is the publisher's (the key renames undone by torchvision's own upgrades)
    theirs = models[publisher].state_dict()
    for key, value in detector.model.state_dict().items():
        if not key.endswith("num_batches_tracked"):
            assert torch.equal(value, theirs[key]), key
    assert detector.model.rpn.anchor_generator.sizes == ANCHOR_LAYOUTS[anchors].sizes

    frames = [frame(1), frame(2)]
    regions = detector.detect(frames)
    for found in regions:
        assert len(found.boxes) and found.features.shape == (len(found.boxes), 1024)
        assert (found.features >= 0).all() and ANSWER in set(found.classes)
    assert detector.class_names[ANSWER] == CLASS_PRESETS[preset].names[ANSWER]
    given = detector.regions_for_boxes(frames, [regions[0].boxes[:3], regions[1].boxes[:2]], [[1, 2, 3], [4, 5]])
    assert given[0].features.shape == (3, 1024) and given[1].features.shape == (2, 1024)
    assert np.allclose(given[0].features, regions[0].features[:3], atol=1e-4)  # the same head at the same boxes


def test_a_class_names_file_serves_as_well_as_a_preset(fakes, tmp_path):
    folder, _ = fakes
    names = tmp_path / "alfworld.classes.txt"
    save_class_names(names, CLASS_PRESETS["alfworld-objects"].names)
    detector = load_detector(DetectorConfig(weights=folder / "alfworld.pth", classes=names, **SMALL))
    assert detector.describe()["classes_preset"] is None and detector.describe()["classes_path"] == str(names)
    assert detector.class_names == CLASS_PRESETS["alfworld-objects"].names


def test_other_layouts_are_refused_saying_what_was_found(fakes, tmp_path):
    folder, _ = fakes
    with pytest.raises(
        DetectorWeightsError, match=r"119 classes but the class names list 74 \(preset 'alfworld-objects'\)"
    ):
        load_detector(DetectorConfig(weights=folder / "moca.pth", classes="alfworld-objects", **SMALL))
    model = publisher_model(10, "torchvision")
    odd = model.state_dict()
    odd["rpn.head.cls_logits.weight"] = torch.zeros(15, 256, 1, 1)
    torch.save(odd, tmp_path / "odd.pth")
    with pytest.raises(DetectorWeightsError, match=r"15 anchors per location .*3 \(torchvision\), 32 \(alfworld\)"):
        load_detector(DetectorConfig(weights=tmp_path / "odd.pth", classes="moca", **SMALL))
    torch.save(resnet50(weights=None).state_dict(), tmp_path / "classifier.pth")
    with pytest.raises(DetectorWeightsError, match=r"not a torchvision Faster/Mask R-CNN state dict: no box predictor"):
        load_detector(DetectorConfig(weights=tmp_path / "classifier.pth", classes="moca", **SMALL))
    broken = model.state_dict()
    del broken["roi_heads.box_head.fc6.weight"]
    save_class_names(tmp_path / "ten.txt", ["__background__", *OBJECT_TYPES[:9]])
    torch.save(broken, tmp_path / "broken.pth")
    with pytest.raises(DetectorWeightsError, match=r"(?s)anchors torchvision.*Missing key.*fc6\.weight"):
        load_detector(DetectorConfig(weights=tmp_path / "broken.pth", classes=tmp_path / "ten.txt", **SMALL))


def test_a_published_preset_without_weights_names_the_download(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    with pytest.raises(DetectorWeightsError, match=r"run `alfredfc weights download moca`"):
        load_detector(DetectorConfig(classes="moca"))


def detector_build_args(root, out, weights, classes, source="fasterrcnn_resnet50_fpn"):
    return build_args(
        root,
        out,
        "--detector",
        source,
        "--detector-weights",
        str(weights),
        "--detector-classes",
        str(classes),
        "--set",
        "detector.random_init=false",
        *(item for key, value in SMALL.items() for item in ("--set", f"detector.{key}={value}")),
    )


@pytest.mark.slow
def test_cli_builds_with_a_moca_file_and_the_moca_preset(fakes, synth_root, tmp_path):
    folder, _ = fakes
    out = tmp_path / "moca-build"
    assert main(detector_build_args(synth_root, out, folder / "moca.pth", "moca")) == 0
    detector = json.loads((out / "manifest.json").read_text())["detector"]
    assert detector["num_classes"] == 119 and detector["classes_preset"] == "moca"
    assert detector["layout"]["anchors"] == "torchvision" and detector["layout"]["model"].startswith("Mask R-CNN")
    assert detector["weights_sha256"] == hashlib.sha256((folder / "moca.pth").read_bytes()).hexdigest()


@pytest.mark.slow
def test_cli_builds_with_an_alfworld_file_and_a_class_names_file(fakes, synth_root, tmp_path):
    """The oracle's boxes (ALFRED types mapped onto ALFWorld's label names) with the features of ALFWorld's head."""
    folder, _ = fakes
    names = tmp_path / "alfworld.classes.txt"
    save_class_names(names, CLASS_PRESETS["alfworld-objects"].names)
    out = tmp_path / "alfworld-build"
    assert main(detector_build_args(synth_root, out, folder / "alfworld.pth", names, source="oracle")) == 0
    detector = json.loads((out / "manifest.json").read_text())["detector"]
    assert detector["num_classes"] == 74 and detector["classes_preset"] is None
    assert detector["classes_path"] == str(names) and detector["layout"]["anchors_per_location"] == 32
    assert main(["validate", str(out)]) == 0


@pytest.mark.slow
def test_detector_eval_runs_a_published_file_end_to_end(fakes, synth_root, tmp_path, capsys):
    folder, _ = fakes
    figures = tmp_path / "eval.json"
    argv = ["detector", "eval", "--alfred-root", str(synth_root), "--weights", str(folder / "film.pth")]
    argv += ["--classes", "film-receptacles", "--min-size", "160", "--max-size", "160", "--frame-stride", "50"]
    assert main([*argv, "--json", str(figures)]) == 0
    assert "ground truth found at IoU >= 0.7" in capsys.readouterr().out
    evaluation = json.loads(figures.read_text())
    assert set(evaluation["coco"]) >= {"AP", "AP50"} and evaluation["recall"]["train"]["pairs"] > 0


# ---------------------------------------------------------------- the mask head as the placed object's mask source

MASK_SOURCE = ("--set", "mask.source=detector")


def answering_file(path, types: list[str]) -> float:
    """MOCA's layout whose heads are made to answer: every proposal scores each of ``types`` alike (the box
    predictor's class weights zeroed, their biases 8) and every mask fills its box (the mask logits 8); the score each
    detection gets."""
    names = CLASS_PRESETS["moca"].names
    model = publisher_model(len(names), "torchvision")
    predictor, masks = model.roi_heads.box_predictor.cls_score, model.roi_heads.mask_predictor.mask_fcn_logits
    with torch.no_grad():
        predictor.weight.zero_()
        predictor.bias.zero_()
        predictor.bias[[names.index(t) for t in types]] = 8.0
        masks.weight.zero_()
        masks.bias.fill_(8.0)
    torch.save(legacy_state_dict(model), path, _use_new_zipfile_serialization=False)
    return float(torch.softmax(predictor.bias.detach(), 0)[names.index(types[0])])


@pytest.fixture(scope="module")
def unreplayed(tmp_path_factory):
    """A synthetic root without replay masks (where a mask source is used) and a MOCA-layout file answering its
    target types."""
    folder = tmp_path_factory.mktemp("unreplayed")
    assert main(["synth", "--out", str(folder / "root"), "--episodes", "8", "--seed", "7"]) == 0
    scans = [s for s in walk_episodes(folder / "root") if s.status == "ok"]
    score = answering_file(folder / "moca.pth", sorted({s.pair.object_type for s in scans}))
    return folder, scans, score


def test_the_mask_head_gives_each_detection_of_a_type_its_mask(unreplayed):
    folder, scans, score = unreplayed
    detector = load_detector(DetectorConfig(weights=folder / "moca.pth", classes="moca", **SMALL))
    assert detector.has_mask_head and detector.describe()["model"].startswith("torchvision MaskRCNN")
    pair = scans[0].pair
    after = load_frame(frame_path(pair.episode, pair.put.last_image))
    found = detector.type_masks(after, pair.object_type)
    assert len(found.boxes) and np.allclose(found.scores, score, atol=1e-5)
    assert found.masks.shape == (len(found.boxes), 300, 300) and found.masks.dtype == bool
    for box, mask in zip(found.boxes, found.masks):  # a mask answering 1 everywhere fills its box, and only it
        ys, xs = np.nonzero(mask)
        assert abs(xs.min() - box[0]) <= 1.5 and abs(xs.max() + 1 - box[2]) <= 1.5, box
        assert abs(ys.min() - box[1]) <= 1.5 and abs(ys.max() + 1 - box[3]) <= 1.5, box
    unanswered = next(t for t in OBJECT_TYPES if t not in {s.pair.object_type for s in scans})
    assert len(detector.type_masks(after, unanswered).boxes) == 0


@pytest.mark.slow
def test_a_detected_mask_is_kept_or_rejected_by_the_estimates_rule(unreplayed):
    folder, scans, score = unreplayed
    detector = load_detector(DetectorConfig(weights=folder / "moca.pth", classes="moca", **SMALL))
    names, regions = detector.class_names, RegionsConfig()
    results = [extract_or_reject(s, MaskConfig(min_confidence=0.1), regions, names, detector.type_masks) for s in scans]
    kept = [r for r in results if isinstance(r, ExtractedPair)]
    assert kept and all(r.mask_method == "detected" and r.mask_confidence == recorded(score) for r in kept)
    assert {r["reason"] for r in results if not isinstance(r, ExtractedPair)} <= {"mask_not_detected"}
    scan = kept[0].scan
    rejected = extract_or_reject(scan, MaskConfig(min_confidence=0.5), regions, names, detector.type_masks)
    assert rejected["reason"] == "mask_uncertain" and rejected["mask_confidence"] == pytest.approx(score)
    assert "detected mask confidence 0.124 < mask.min_confidence 0.5" in rejected["message"]
    flagged = extract_or_reject(
        scan, MaskConfig(min_confidence=0.5, uncertain="keep"), regions, names, detector.type_masks
    )
    assert flagged.mask_uncertain and flagged.mask_method == "detected"
    estimated = extract_or_reject(scan, MaskConfig(min_confidence=0.1), regions, names)
    assert estimated.mask_method == "estimated" and not np.array_equal(estimated.destination, kept[0].destination)


@pytest.mark.slow
def test_cli_builds_with_the_mask_heads_masks(unreplayed, tmp_path, capsys):
    folder, _, score = unreplayed
    out = tmp_path / "detected"
    argv = detector_build_args(folder / "root", out, folder / "moca.pth", "moca")
    assert main([*argv, *MASK_SOURCE, "--set", "mask.min_confidence=0.1"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["recipe"]["mask"]["source"] == "detector"
    pairs = [json.loads(line) for line in (out / "pairs.jsonl").read_text().splitlines()]
    assert pairs and {(p["mask_method"], p["mask_confidence"]) for p in pairs} == {("detected", recorded(score))}
    assert main(["validate", str(out)]) == 0
    capsys.readouterr()
    assert main(["stats", str(out)]) == 0
    assert f"masks: replay 0, estimated 0, detected {len(pairs)} (confidence min 0.12" in capsys.readouterr().out


def test_the_detector_mask_source_needs_a_mask_head(unreplayed, tmp_path, capsys):
    folder, _, _ = unreplayed
    assert main([*build_args(folder / "root", tmp_path / "out"), *MASK_SOURCE]) != 0
    assert "mask.source = 'detector' needs a Mask R-CNN weights file" in capsys.readouterr().err
    faster = load_detector(DetectorConfig(random_init=True, **SMALL))
    with pytest.raises(RecipeError, match="no mask head"):
        faster.type_masks(np.zeros((300, 300, 3), np.uint8), "Apple")
