"""The placement rule of the six task types (alfred.pairs) against a second extraction over the raw JSON.

The second extraction is written here, apart from the reader: plain loops over ``plan.low_actions``, the images'
``low_idx`` and masks decoded with numpy. It runs on the real files of ../shared/alfred (every valid_seen and
valid_unseen trajectory of the six types: 474 placements, the test pool) and, when ``ALFREDFC_ALFRED_ALL`` names a
json_2.1.0 folder of the whole of askforalfred/alfred ``data/json_2.1.0`` (commit f91f4c0c), on all 6,286
trajectories of the six types:
7,408 placements (a movable-receptacle episode's pair: the movable receptacle taken to ``parent_target``).
"""

import json
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from helpers import SHARED, VENDORED_JSON, needs_shared, real_trials_plus_build

from alfredfc.cli import main

SIX_TYPES = (
    "pick_and_place_simple",
    "pick_two_obj_and_place",
    "pick_and_place_with_movable_recep",
    "pick_heat_then_place_in_recep",
    "pick_cool_then_place_in_recep",
    "pick_clean_then_place_in_recep",
)
SHARED_ROOT = SHARED / "alfred" / "json_2.1.0"
ALL_ROOT = Path(os.environ.get("ALFREDFC_ALFRED_ALL", "/nonexistent"))
VALID = ("valid_seen", "valid_unseen")
# placements per task type, counted by hand-checked loops over the real files (the note of issue 24)
VALID_PLACEMENTS = {
    "pick_and_place_simple": 76,
    "pick_two_obj_and_place": 108,
    "pick_and_place_with_movable_recep": 67,
    "pick_heat_then_place_in_recep": 76,
    "pick_cool_then_place_in_recep": 74,
    "pick_clean_then_place_in_recep": 73,
}
ALL_PLACEMENTS = {
    "pick_and_place_simple": 1088,
    "pick_two_obj_and_place": 2309,
    "pick_and_place_with_movable_recep": 1055,
    "pick_heat_then_place_in_recep": 994,
    "pick_cool_then_place_in_recep": 994,
    "pick_clean_then_place_in_recep": 968,
}
ALL_REJECTS = {"no_pickup_put_pair": 22 + 8}  # sliced targets cut where they lie: simple 22, pick two 8


def second_extraction(traj_path: Path) -> list[dict]:
    """Placements of one trajectory: per objectId of the carried type (the target, or the movable receptacle), its
    first pickup and its last put."""
    data = json.loads(traj_path.read_text(encoding="utf-8"))
    pddl = data["pddl_params"]
    wanted = pddl["object_target"] + ("Sliced" if pddl["object_sliced"] else "")
    if data["task_type"] == "pick_and_place_with_movable_recep":
        wanted = pddl["mrecep_target"]

    def kind(object_id):
        parts = object_id.split("|")
        return (
            parts[4].rsplit("_", 1)[0] if len(parts) == 5 and "_" in parts[4] else parts[-1 if len(parts) == 5 else 0]
        )

    def box(runs):
        flat = np.zeros(300 * 300, bool)
        for start, length in runs:
            flat[start : start + length] = True
        rows, cols = np.nonzero(flat.reshape(300, 300))
        return [float(cols.min()), float(rows.min()), float(cols.max() + 1), float(rows.max() + 1)]

    frames = {}
    for k, image in enumerate(data["images"]):
        frames.setdefault(image["low_idx"], []).append(k)
    order, first, last, hand = [], {}, {}, None
    for low_idx, action in enumerate(data["plan"]["low_actions"]):
        api = action["api_action"]
        if api["action"] == "PickupObject":
            hand = api["objectId"]
            if kind(hand) == wanted and hand not in first:
                order.append(hand)
                first[hand] = (low_idx, action)
        elif api["action"] == "PutObject" and api["objectId"] == hand:
            hand = None
            if api["objectId"] in first:
                last[api["objectId"]] = (low_idx, action)
    placements = []
    for object_id in (o for o in order if o in last):
        (pick_low, pick), (put_low, put) = first[object_id], last[object_id]
        placements.append(
            {
                "placement": len(placements),
                "object_type": kind(object_id),
                "receptacle_type": kind(put["api_action"]["receptacleObjectId"]),
                "target_image": "%09d.jpg" % frames[pick_low][0],
                "destination_image": "%09d.jpg" % frames[put_low][-1],
                "target_box": box(pick["discrete_action"]["args"]["mask"]),
                "destination_box": box(put["discrete_action"]["args"]["mask"]),
            }
        )
    return placements


def check_root(root: Path, tmp_path: Path) -> tuple[Counter, Counter]:
    """``scan --jsonl`` of the six types against the second extraction, line by line: placements per (type, split),
    rejects per (reason, split)."""
    lines_path = tmp_path / "placements.jsonl"
    assert (
        main(
            [
                "scan",
                "--alfred-root",
                str(root),
                "--task-types",
                ",".join(SIX_TYPES),
                "--json",
                "--jsonl",
                str(lines_path),
            ]
        )
        == 0
    )
    lines = [json.loads(line) for line in lines_path.read_text(encoding="utf-8").splitlines()]
    by_episode = {}
    for line in lines:
        if line["alfred_split"] not in ("train",) + VALID:
            continue  # the test splits' files have no plan
        by_episode.setdefault(line["episode"], []).append(line)
    placements, rejects = Counter(), Counter()
    trajectories = sorted(p for t in SIX_TYPES for p in root.glob(f"*/{t}-*/*/traj_data.json"))
    assert len(trajectories) == len(by_episode)
    for traj in trajectories:
        episode_id = "/".join(traj.parts[-4:-1])
        expected, found = second_extraction(traj), by_episode[episode_id]
        if not expected:
            assert [(f["placement"], f["target_box"]) for f in found] == [(None, None)], episode_id
            rejects[found[0]["status"], traj.parts[-4]] += 1
            continue
        assert [f["status"] for f in found] == ["ok"] * len(expected), episode_id
        for want, got in zip(expected, found, strict=True):
            assert {key: got[key] for key in want} == want, episode_id
        placements[traj.parts[-3].split("-")[0], traj.parts[-4]] += len(expected)
    return placements, rejects


def per_type(counts: Counter, splits=("train",) + VALID) -> dict:
    found = Counter()
    for (key, split), count in counts.items():
        if split in splits:
            found[key] += count
    return dict(found)


@pytest.mark.slow
@needs_shared("alfred/json_2.1.0")
def test_placements_of_the_real_valid_splits(tmp_path):
    placements, rejects = check_root(SHARED_ROOT, tmp_path)
    assert per_type(placements, VALID) == VALID_PLACEMENTS and sum(VALID_PLACEMENTS.values()) == 474
    assert per_type(rejects, VALID) == {"no_pickup_put_pair": 2}  # two pick-two episodes whose slices are cut in place


@pytest.mark.slow
@pytest.mark.skipif(not (ALL_ROOT / "train").is_dir(), reason="ALFREDFC_ALFRED_ALL names no json_2.1.0 folder")
def test_placements_of_every_real_trajectory(tmp_path):
    placements, rejects = check_root(ALL_ROOT, tmp_path)
    assert per_type(placements) == ALL_PLACEMENTS and sum(ALL_PLACEMENTS.values()) == 7408
    assert per_type(placements, VALID) == VALID_PLACEMENTS
    assert per_type(rejects) == ALL_REJECTS


def test_placements_of_the_vendored_real_files(tmp_path):
    """On every machine: one real file per case (tests/fixtures/alfred-json/README.md)."""
    vendored = VENDORED_JSON
    placements, rejects = check_root(vendored, tmp_path)
    assert per_type(placements) == {
        "pick_and_place_simple": 5,
        "pick_two_obj_and_place": 2,
        "pick_and_place_with_movable_recep": 2,
        "pick_heat_then_place_in_recep": 1,
        "pick_cool_then_place_in_recep": 1,
        "pick_clean_then_place_in_recep": 1,
    }
    assert per_type(rejects) == {"no_pickup_put_pair": 1}
    lines = [json.loads(line) for line in (tmp_path / "placements.jsonl").read_text().splitlines()]
    destinations = {
        (line["episode"].split("-")[0].split("/")[1], line["episode"].split("-")[1], line["placement"]): (
            line["object_type"],
            line["receptacle_type"],
        )
        for line in lines
        if line["status"] == "ok" and "simple" not in line["episode"]
    }
    assert destinations == {  # a movable-receptacle pair: the Cup taken to the final receptacle the goal names
        ("pick_two_obj_and_place", "SoapBar", 0): ("SoapBar", "GarbageCan"),
        ("pick_two_obj_and_place", "SoapBar", 1): ("SoapBar", "GarbageCan"),
        ("pick_and_place_with_movable_recep", "ButterKnife", 0): ("Cup", "SinkBasin"),
        ("pick_and_place_with_movable_recep", "Spoon", 0): ("Cup", "SinkBasin"),
        ("pick_heat_then_place_in_recep", "Tomato", 0): ("Tomato", "GarbageCan"),
        ("pick_cool_then_place_in_recep", "Pan", 0): ("Pan", "StoveBurner"),
        ("pick_clean_then_place_in_recep", "DishSponge", 0): ("DishSponge", "BathtubBasin"),
    }


@pytest.mark.slow
@needs_shared("alfred-real-pixels/full_2.1.0")
def test_alfred_fc_plus_builds_the_real_trials_keyed_by_placement(tmp_path, capsys):
    """The real frames of a pick_heat, a pick_two and a pick_clean trial through the ALFRED-fc+ task types: pairs and
    rejects keyed by (episode, placement), every placement in exactly one of them, and the build validates."""
    out = tmp_path / "plus"
    assert main(real_trials_plus_build(out)) == 0
    pairs = [json.loads(line) for line in (out / "pairs.jsonl").read_text().splitlines()]
    rejects = [json.loads(line) for line in (out / "rejects.jsonl").read_text().splitlines()]
    keys = sorted(
        [(p["episode"].split("/")[1].split("-")[0], p["placement"]) for p in pairs]
        + [(r["episode"].split("/")[1].split("-")[0], r["placement"]) for r in rejects if r["stage"] != "samples"]
    )
    assert keys == [
        ("pick_clean_then_place_in_recep", 0),
        ("pick_heat_then_place_in_recep", 0),
        ("pick_two_obj_and_place", 0),
        ("pick_two_obj_and_place", 1),
    ]
    assert {(p["object_type"], p["receptacle_type"]) for p in pairs} <= {
        ("TomatoSliced", "SinkBasin"),
        ("SprayBottle", "CounterTop"),
        ("Plate", "Fridge"),
    }
    assert main(["validate", str(out)]) == 0
