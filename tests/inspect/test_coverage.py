"""Which pairs a detector's classes can name (``alfredfc.inspect.coverage``): counted by hand on made-up pairs, shown
by ``scan``, ``stats --alfred-root`` and ``report`` for the recipe's classes (COCO, a preset, a class-names file), and
measured on the real JSON: the figures of docs/detector.md's table."""

from __future__ import annotations

import json
from collections import Counter

import pytest
from helpers import SHARED, VENDORED_JSON, needs_shared

from alfredfc.alfred.pairs import PLACEMENT_TASK_TYPES
from alfredfc.cli import main
from alfredfc.inspect.coverage import CoverageRow, coverage, scan_pair_types
from alfredfc.recipe.classes import described_class_names, save_class_names
from alfredfc.recipe.published import CLASS_PRESETS, COCO_CLASSES, named_types

SIX = ",".join(PLACEMENT_TASK_TYPES)
PAIRS = [
    ("pick_and_place_simple", "train", "Mug", "Cabinet"),
    ("pick_and_place_simple", "train", "AlarmClock", "Desk"),
    ("pick_and_place_simple", "valid_seen", "Apple", "Fridge"),
    ("pick_two_obj_and_place", "valid_unseen", "KeyChain", "Sofa"),
]


def test_coverage_counts_the_pairs_whose_types_the_classes_name():
    coco = coverage(PAIRS, COCO_CLASSES, "coco")  # cup names Mug, clock AlarmClock, apple, refrigerator, couch
    assert coco.task_types == {
        "pick_and_place_simple": CoverageRow(pairs=3, target=3, destination=1, both=1),
        "pick_two_obj_and_place": CoverageRow(pairs=1, target=0, destination=1, both=0),
        "all": CoverageRow(pairs=4, target=3, destination=2, both=1),
    }
    assert coco.splits == {
        "train": CoverageRow(2, 2, 0, 0),
        "valid_seen": CoverageRow(1, 1, 1, 1),
        "valid_unseen": CoverageRow(1, 0, 1, 0),
    }
    assert coco.unnamed_targets == {"KeyChain": 1} and coco.unnamed_destinations == {"Cabinet": 1, "Desk": 1}
    assert coverage(PAIRS, CLASS_PRESETS["moca"].names, "moca").task_types["all"] == CoverageRow(4, 4, 4, 4)
    # ALFWorld's off-by-one: its first sorted class (AlarmClock) is the background, never detected
    objects = coverage(PAIRS, CLASS_PRESETS["alfworld-objects"].names, "alfworld-objects")
    assert objects.unnamed_targets == {"AlarmClock": 1} and objects.task_types["all"] == CoverageRow(4, 3, 0, 0)


def scan_coverage(capsys, *args) -> dict:
    assert main(["scan", "--json", "--alfred-root", str(VENDORED_JSON), "--task-types", SIX, *args]) == 0
    return json.loads(capsys.readouterr().out)["coverage"]


def test_scan_and_stats_show_the_coverage_of_the_recipes_classes(tmp_path, capsys):
    """The vendored real files: 12 pairs; COCO names both types of the two movable-receptacle pairs (a Cup carried
    to a SinkBasin) and no other pair's."""
    coco = scan_coverage(capsys)
    assert coco["classes"] == "coco" and coco["task_types"]["all"] == {
        "pairs": 12,
        "target": 2,
        "destination": 3,
        "both": 2,
    }
    assert coco["unnamed_destinations"]["GarbageCan"] == 4 and "Toilet" not in coco["unnamed_destinations"]
    assert list(coco["task_types"])[:2] == ["pick_and_place_simple", "pick_two_obj_and_place"]
    moca = scan_coverage(capsys, "--detector-classes", "moca")
    assert moca["task_types"]["all"]["both"] == 12 and not moca["unnamed_targets"]
    names = tmp_path / "mine.classes.txt"
    save_class_names(names, ["__background__", "SoapBottle", "Toilet"])
    mine = scan_coverage(capsys, "--detector-classes", str(names))
    assert mine["classes"] == str(names) and mine["task_types"]["all"]["both"] == 1  # SoapBottle -> Toilet
    assert main(["scan", "--alfred-root", str(VENDORED_JSON), "--detector-classes", str(tmp_path / "none.txt")]) == 1
    assert "none.txt: class-names file not found" in capsys.readouterr().err

    assert main(["stats", "--alfred-root", str(VENDORED_JSON), "--detector-classes", "alfworld-receptacles"]) == 0
    text = capsys.readouterr().out
    assert "detector classes alfworld-receptacles" in text and "target types it cannot name (pairs): " in text
    assert "destination types it cannot name (pairs): none" in text


def test_a_builds_classes_are_read_back_from_its_manifest(tmp_path):
    assert described_class_names({"weights_source": "torch-hub-coco-v1"}) == (COCO_CLASSES, "coco")
    assert described_class_names({"classes_preset": "et"}) == (CLASS_PRESETS["et"].names, "et")
    weights = tmp_path / "det.pth"
    assert described_class_names({"weights_source": "file", "weights_path": str(weights)}) is None  # moved away
    save_class_names(weights.with_suffix(".classes.txt"), ["__background__", "Mug"])
    found = {"weights_source": "file", "weights_path": str(weights)}
    assert described_class_names(found) == (("__background__", "Mug"), str(weights.with_suffix(".classes.txt")))


# docs/detector.md "Which types a detector can name": (target, destination, both) pairs on the real JSON
REAL_ALFRED_FC = {
    "coco": (302, 401, 137),
    "moca": (1088, 1088, 1088),
    "et": (1088, 1088, 1088),
    "alfworld-objects": (1064, 0, 0),
    "alfworld-receptacles": (0, 1005, 0),
    "film-receptacles": (0, 1005, 0),
}
# both types named in ALFRED-fc+'s test pool (valid_seen + valid_unseen of the six types: 474 pairs; a movable-
# receptacle pair is the receptacle to parent_target since issue 32, so no ALFWorld object list names both)
REAL_TEST_POOL_PLUS = {"coco": 36, "moca": 474, "et": 474, "alfworld-objects": 0}
REAL_TEST_POOL_PLUS |= {"alfworld-receptacles": 0, "film-receptacles": 0}


@pytest.mark.slow
@needs_shared("alfred/json_2.1.0")
def test_the_documented_coverage_of_the_real_json():
    from alfredfc.alfred.walk import walk_episodes

    root = SHARED / "alfred" / "json_2.1.0"
    scans = [s for s in walk_episodes(root, task_types=tuple(PLACEMENT_TASK_TYPES), check_frames=False) if s.pair]
    pairs = scan_pair_types(scans)
    for classes, (target, destination, both) in REAL_ALFRED_FC.items():
        names = COCO_CLASSES if classes == "coco" else CLASS_PRESETS[classes].names
        found = coverage(pairs, names, classes)
        row = found.task_types["pick_and_place_simple"]
        assert (row.pairs, row.target, row.destination, row.both) == (1088, target, destination, both), classes
        valid = coverage([p for p in pairs if p[1] != "train"], names, classes).task_types["all"]
        assert valid.pairs == 474 and valid.both == REAL_TEST_POOL_PLUS[classes], classes
    # DATASHEET.md "Which detector the paper's counts need": the instructions of the pairs COCO's classes name
    named = named_types(COCO_CLASSES)
    simple = [s for s in scans if s.episode.task_type == "pick_and_place_simple"]
    instructions = Counter()
    for scan in simple:
        group = "train" if scan.alfred_split == "train" else "test"
        both = scan.pair.object_type in named and scan.pair.receptacle_type in named
        for kind in (
            "all",
            *(["both"] if both else []),
            *(["destination"] if scan.pair.receptacle_type in named else []),
        ):
            instructions[group, kind] += len(scan.episode.annotations)
    assert instructions == {
        ("train", "all"): 3178,
        ("train", "both"): 402,
        ("train", "destination"): 1189,
        ("test", "all"): 242,
        ("test", "both"): 27,
        ("test", "destination"): 71,
    }
