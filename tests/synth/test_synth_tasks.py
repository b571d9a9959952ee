"""Synthetic roots of ALFRED's six placement task types (alfredfc/synth/tasks.py): the real plan shapes, task folder
names and pddl_params, read back by the real reader (`scan`: pick two gives two placements, the others one), and
the ALFRED-fc+ demo (recipes/demo-plus.toml) built end to end and validated."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from alfredfc.cli import main
from alfredfc.paths import RECIPES_DIR
from alfredfc.synth.root import TASK_TYPES

SIX = ",".join(TASK_TYPES)


@pytest.fixture(scope="module")
def six_type_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("six") / "alfred"
    assert (
        main(["synth", "--out", str(root), "--episodes", "12", "--seed", "3", "--replay-masks", "--task-types", SIX])
        == 0
    )
    return root


def test_scan_finds_the_placements_of_each_type(six_type_root, tmp_path):
    jsonl = tmp_path / "scan.jsonl"
    assert (
        main(
            ["scan", "--alfred-root", str(six_type_root), "--task-types", SIX, "--check-frames", "--jsonl", str(jsonl)]
        )
        == 0
    )
    lines = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert all(line["status"] == "ok" for line in lines), [line for line in lines if line["status"] != "ok"]
    per_episode = Counter(line["episode"] for line in lines)
    for episode, count in per_episode.items():
        task_type = episode.split("/")[1].split("-")[0]
        assert count == (2 if task_type == "pick_two_obj_and_place" else 1), episode
    assert Counter(e.split("/")[1].split("-")[0] for e in per_episode) == dict.fromkeys(TASK_TYPES, 2)
    movable = [line for line in lines if "movable_recep" in line["episode"]]
    for line in movable:  # the pair is the movable receptacle taken to parent_target (the goal's final receptacle)
        _task, _target, mrecep, parent = line["episode"].split("/")[1].split("-")[:4]
        assert (line["object_type"], line["receptacle_type"]) == (mrecep, parent)


def _type(object_id: str) -> str:
    """The ALFRED type of an objectId ('Sink|...|SinkBasin' -> 'SinkBasin', 'Apple|...|AppleSliced_1' ->
    'AppleSliced'); '' for none."""
    parts = object_id.split("|")
    return parts[-1].split("_")[0] if len(parts) > 4 else parts[0]


def test_plans_have_the_real_shapes_and_names(six_type_root):
    for path in sorted((six_type_root / "full_2.1.0").glob("*/*/*/traj_data.json")):
        data = json.loads(path.read_text())
        params, task_type = data["pddl_params"], data["task_type"]
        target = params["object_target"] + ("Sliced" if params["object_sliced"] else "")
        scene = data["scene"]["scene_num"]
        assert path.parent.parent.name == (
            f"{task_type}-{target}-{params['mrecep_target'] or 'None'}-{params['parent_target']}-{scene}"
        )
        steps = [
            (api["action"], _type(api["objectId"]), _type(api.get("receptacleObjectId", "")))
            for api in (low["api_action"] for low in data["plan"]["low_actions"])
            if "objectId" in api
        ]
        picks_puts = [(a, o, r) for a, o, r in steps if a in ("PickupObject", "PutObject")]
        high = [h["discrete_action"]["action"] for h in data["plan"]["high_pddl"]]
        assert high[-1] == "NoOp" and len(data["turk_annotations"]["anns"][0]["high_descs"]) == len(high) - 1
        if task_type == "pick_two_obj_and_place":
            assert [(a, o) for a, o, _ in picks_puts] == [("PickupObject", target), ("PutObject", target)] * 2
            ids = {
                low["api_action"]["objectId"]
                for low in data["plan"]["low_actions"]
                if low["api_action"]["action"] == "PickupObject"
            }
            assert len(ids) == 2  # two objects of the target type
        elif task_type == "pick_and_place_with_movable_recep":
            mrecep = params["mrecep_target"]
            assert picks_puts == [
                ("PickupObject", target, ""),
                ("PutObject", target, mrecep),
                ("PickupObject", mrecep, ""),
                ("PutObject", mrecep, params["parent_target"]),
            ]
        elif task_type != "pick_and_place_simple":
            appliance = {"heat": "Microwave", "cool": "Fridge", "clean": "SinkBasin"}[task_type.split("_")[1]]
            assert [(a, r) for a, o, r in picks_puts] == [
                ("PickupObject", ""),
                ("PutObject", appliance),
                ("PickupObject", ""),
                ("PutObject", params["parent_target"]),
            ]
            assert {o for _, o, _ in picks_puts} == {target}
            assert high.count("PickupObject") == 1 and {"HeatObject", "CoolObject", "CleanObject"} & set(high)
            if appliance == "Microwave":
                assert ("ToggleObjectOn", "Microwave", "") in steps


def test_synth_refuses_an_unknown_task_type(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["synth", "--out", str(tmp_path / "r"), "--episodes", "2", "--task-types", "pick_and_slice"])
    assert "task types must be some of" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_demo_of_alfred_fc_plus_builds_six_types_and_validates(tmp_path, capsys):
    out = tmp_path / "demo-out"
    args = [
        "demo",
        "--recipe",
        str(RECIPES_DIR / "demo-plus.toml"),
        "--out",
        str(out),
        "--episodes",
        "12",
        "--set",
        "split.sizes.train=30",
        "--set",
        "split.sizes.val=6",
        "--set",
        "split.sizes.test=10",
    ]
    assert main(args) == 0
    assert "episodes of pick_and_place_simple, pick_two_obj_and_place" in capsys.readouterr().out
    dataset = out / "alfred-fc"
    assert main(["validate", str(dataset)]) == 0
    pairs = [json.loads(line) for line in (dataset / "pairs.jsonl").read_text().splitlines()]
    rejects = [json.loads(line) for line in (dataset / "rejects.jsonl").read_text().splitlines()]
    keys = {(line["episode"], line["placement"]) for line in pairs + rejects}  # a pair may also have samples cut
    assert len(keys) == 14  # 12 episodes, two of them pick two
    assert {p["episode"].split("/")[1].split("-")[0] for p in pairs} == set(TASK_TYPES)
    two = Counter(p["episode"] for p in pairs if "pick_two" in p["episode"])
    assert sorted({p["placement"] for p in pairs if two.get(p["episode"]) == 2}) == [0, 1]
