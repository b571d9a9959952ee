"""The ALFRED reader: trajectory parsing, pair selection on every real action pattern, layout walking, frame files.

Synthetic trajectories follow the real schema (see ../shared/alfred/README.md); the real files are checked when
../shared/alfred exists, against a second extraction written with plain loops over the raw JSON.
"""

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import FIXTURES, SHARED, VENDORED_JSON, lying_image, shared_marks
from PIL import Image

from alfredfc.alfred.files import header_size
from alfredfc.alfred.frames import frame_file_name, frame_path, load_frame
from alfredfc.alfred.pairs import find_placements
from alfredfc.alfred.rle import decode_rle
from alfredfc.alfred.summary import scan_record
from alfredfc.alfred.trajectory import object_type, read_episode
from alfredfc.alfred.types import ALL_SPLITS
from alfredfc.alfred.walk import find_split_dirs, walk_episodes
from alfredfc.cli import main
from alfredfc.errors import AlfredRootError, EpisodeError

REAL_ROOT = SHARED / "alfred" / "json_2.1.0"
# real files on every machine: 6 pick_and_place_simple trajectories, one per rule case (tests/fixtures/alfred-json)
VENDORED_ROOT = VENDORED_JSON
# (root, pick_and_place_simple trajectories, of which without a pair)
REAL_ROOTS = [
    pytest.param(VENDORED_ROOT, 6, 1, id="vendored"),
    pytest.param(REAL_ROOT, 1034 + 46 + 30, 22, id="shared", marks=shared_marks("alfred/json_2.1.0")),
]

APPLE, KNIFE, DESK, FRIDGE = (
    "Apple|+01.00|+00.90|-02.00",
    "ButterKnife|+00.50|+00.90|-01.00",
    "Desk|-00.87|-00.01|-02.44",
    "Fridge|+02.00|+00.00|-03.00",
)
SLICE = APPLE + "|AppleSliced_3"


def rect_rle(x1, y1, x2, y2):
    """Runs of the rectangle columns x1..x2-1, rows y1..y2-1 (one run per row)."""
    return [[row * 300 + x1, x2 - x1] for row in range(y1, y2)]


def make_traj(
    interactions, sliced=False, target="Apple", parent="Desk", task_type="pick_and_place_simple", anns=2, mrecep=""
):
    """A trajectory with a MoveAhead (1 frame) between interactions; interactions own 15 frames (5 before, 10 after).

    ``interactions``: (action, objectId, receptacleObjectId or None, (x1, y1, x2, y2) mask rectangle)."""
    low_actions, low_counts = [], []
    for action, object_id, receptacle_id, rect in interactions:
        low_actions.append(
            {
                "api_action": {"action": "MoveAhead"},
                "discrete_action": {"action": "MoveAhead_25", "args": {}},
                "high_idx": 0,
            }
        )
        low_counts.append(1)
        api = {"action": action, "objectId": object_id}
        if receptacle_id:
            api["receptacleObjectId"] = receptacle_id
        x1, y1, x2, y2 = rect
        args = {"bbox": [x1, y1 + 1, x2 - 1, y2], "mask": rect_rle(*rect), "point": [(x1 + x2) // 2, (y1 + y2) // 2]}
        low_actions.append({"api_action": api, "discrete_action": {"action": action, "args": args}, "high_idx": 1})
        low_counts.append(15)
    images = [
        {"high_idx": 0, "image_name": "%09d.png" % k, "low_idx": low}
        for k, low in enumerate(low for low, count in enumerate(low_counts) for _ in range(count))
    ]
    return {
        "images": images,
        "pddl_params": {
            "object_sliced": sliced,
            "object_target": target,
            "parent_target": parent,
            "mrecep_target": mrecep,
            "toggle_target": "",
        },
        "plan": {"high_pddl": [], "low_actions": low_actions},
        "scene": {"scene_num": 307, "floor_plan": "FloorPlan307"},
        "task_id": "trial_T0",
        "task_type": task_type,
        "turk_annotations": {
            "anns": [
                {
                    "assignment_id": "a",
                    "task_desc": f"move the apple {k}",
                    "high_descs": ["go", "take"],
                    "votes": [1, 1],
                }
                for k in range(anns)
            ]
        },
    }


def write_traj(root, split, task_dir, trial_dir, traj):
    path = Path(root) / split / task_dir / trial_dir / "traj_data.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(traj if isinstance(traj, str) else json.dumps(traj))
    return path


def pair_of(tmp_path, traj):
    """The one placement of a pick_and_place_simple trajectory."""
    path = write_traj(tmp_path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0", traj)
    (pair,) = find_placements(
        read_episode(path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0"), None
    )
    return pair


def block(traj, low_idx):
    indices = [k for k, image in enumerate(traj["images"]) if image["low_idx"] == low_idx]
    return indices[0], indices[-1]


def test_object_type_rule():
    assert object_type(APPLE) == "Apple"
    assert object_type(SLICE) == "AppleSliced"
    assert object_type("Sink|-01.99|+01.14|-00.98|SinkBasin") == "SinkBasin"
    assert object_type("Glassbottle|+01.00|+00.90|-02.00") == "Glassbottle"


def test_read_episode_fields(tmp_path):
    traj = make_traj(
        [("PickupObject", APPLE, None, (10, 20, 30, 40)), ("PutObject", APPLE, DESK, (50, 60, 120, 90))], anns=3
    )
    path = write_traj(tmp_path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0", traj)
    episode = read_episode(path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0")
    assert episode.episode_id == "train/pick_and_place_simple-Apple-None-Desk-307/trial_T0"
    assert episode.scene == 307 and episode.task_type == "pick_and_place_simple"
    assert [a.repeat_idx for a in episode.annotations] == [0, 1, 2]
    assert episode.annotations[1].task_desc == "move the apple 1" and episode.annotations[1].votes == (1, 1)
    pickup, put = episode.interactions
    assert (pickup.first_image, pickup.last_image) == block(traj, 1)
    assert put.receptacle_type == "Desk" and put.low_idx == 3


@pytest.mark.parametrize(
    "pattern",
    [
        # (interaction sequence, sliced, index of the expected pickup and put among the interactions)
        ([("PickupObject", APPLE, None), ("PutObject", APPLE, DESK)], False, (0, 1)),
        (
            [
                ("PickupObject", APPLE, None),
                ("OpenObject", FRIDGE, None),
                ("PutObject", APPLE, FRIDGE),
                ("CloseObject", FRIDGE, None),
            ],
            False,
            (0, 2),
        ),
        (
            [
                ("OpenObject", FRIDGE, None),
                ("PickupObject", APPLE, None),
                ("CloseObject", FRIDGE, None),
                ("PutObject", APPLE, DESK),
            ],
            False,
            (1, 3),
        ),
        ([("CloseObject", FRIDGE, None), ("PickupObject", APPLE, None), ("PutObject", APPLE, DESK)], False, (1, 2)),
        (
            [
                ("OpenObject", FRIDGE, None),
                ("PickupObject", APPLE, None),
                ("CloseObject", FRIDGE, None),
                ("OpenObject", FRIDGE, None),
                ("PutObject", APPLE, FRIDGE),
                ("CloseObject", FRIDGE, None),
            ],
            False,
            (1, 4),
        ),
        # sliced: the knife is carried and put down first; the slice's pair is the last one
        (
            [
                ("PickupObject", KNIFE, None),
                ("SliceObject", APPLE, None),
                ("PutObject", KNIFE, DESK),
                ("PickupObject", SLICE, None),
                ("PutObject", SLICE, DESK),
            ],
            True,
            (3, 4),
        ),
        # the target picked up twice (never so in the real pick_and_place_simple files; the heat/cool/clean
        # pattern): the first pickup (where it lay), the last put (its final place)
        (
            [
                ("PickupObject", SLICE, None),
                ("PutObject", SLICE, DESK),
                ("OpenObject", FRIDGE, None),
                ("PickupObject", SLICE, None),
                ("CloseObject", FRIDGE, None),
                ("PutObject", SLICE, DESK),
                ("PickupObject", KNIFE, None),
                ("SliceObject", APPLE, None),
            ],
            True,
            (0, 5),
        ),
        (
            [
                ("OpenObject", FRIDGE, None),
                ("PickupObject", SLICE, None),
                ("CloseObject", FRIDGE, None),
                ("PutObject", SLICE, DESK),
                ("PickupObject", KNIFE, None),
                ("SliceObject", APPLE, None),
            ],
            True,
            (1, 3),
        ),
    ],
)
def test_pair_selection_on_real_patterns(tmp_path, pattern):
    sequence, sliced, (pickup_at, put_at) = pattern
    rects = [(10 + 5 * k, 10 + 7 * k, 40 + 5 * k, 50 + 7 * k) for k in range(len(sequence))]
    traj = make_traj([(a, o, r, rect) for (a, o, r), rect in zip(sequence, rects)], sliced=sliced)
    pair = pair_of(tmp_path, traj)
    pickup_low, put_low = 2 * pickup_at + 1, 2 * put_at + 1  # a MoveAhead precedes each interaction
    assert (pair.pickup.low_idx, pair.put.low_idx) == (pickup_low, put_low)
    assert pair.target_image_index == block(traj, pickup_low)[0]
    assert pair.destination_image_index == block(traj, put_low)[1]
    assert pair.target_image == "%09d.jpg" % pair.target_image_index
    x1, y1, x2, y2 = rects[pickup_at]
    assert pair.target_box == (x1, y1, x2, y2)
    assert pair.destination_box == tuple(float(v) for v in rects[put_at])
    assert pair.object_type == ("AppleSliced" if sliced else "Apple")


@pytest.mark.parametrize(
    "sequence",
    [
        [("PickupObject", KNIFE, None), ("SliceObject", APPLE, None)],  # the 13 real knife-only trajectories
        [
            ("PickupObject", KNIFE, None),
            ("OpenObject", FRIDGE, None),
            ("SliceObject", APPLE, None),
            ("CloseObject", FRIDGE, None),
        ],
        [
            ("PickupObject", SLICE, None),
            ("PickupObject", KNIFE, None),
            ("PutObject", SLICE, DESK),
        ],  # another pickup between
    ],
)
def test_no_pair(tmp_path, sequence):
    traj = make_traj([(a, o, r, (10, 10, 20, 20)) for a, o, r in sequence], sliced=True)
    with pytest.raises(EpisodeError) as error:
        pair_of(tmp_path, traj)
    assert error.value.reason == "no_pickup_put_pair"


MUG, MUG2, MICROWAVE, PAN, COUNTER = (
    "Mug|+01.00|+00.90|-01.00",
    "Mug|+02.00|+00.90|-01.00",
    "Microwave|+00.00|+01.00|-02.00",
    "Pan|+00.20|+00.90|-01.50",
    "CounterTop|+00.00|+00.90|-02.00",
)


def placements_of(tmp_path, sequence, task_type, target="Mug", parent="CounterTop", mrecep=""):
    rects = [(10 + 5 * k, 10 + 7 * k, 40 + 5 * k, 50 + 7 * k) for k in range(len(sequence))]
    traj = make_traj(
        [(a, o, r, rect) for (a, o, r), rect in zip(sequence, rects)],
        target=target,
        parent=parent,
        task_type=task_type,
        mrecep=mrecep,
    )
    task_dir = f"{task_type}-{target}-None-{parent}-307"
    path = write_traj(tmp_path, "train", task_dir, "trial_T0", traj)
    pairs = find_placements(read_episode(path, "train", task_dir, "trial_T0"), None)
    return [
        (p.placement, (p.pickup.low_idx - 1) // 2, (p.put.low_idx - 1) // 2, p.target_box, p.receptacle_type)
        for p in pairs
    ], rects


def test_placements_of_the_new_task_types(tmp_path):
    """Heat: first pickup (where it lay) to the last put (not the Microwave); pick two: one placement per object in
    the order of first pickup; movable receptacle: the Pan (the Mug in it) taken to the CounterTop, the final
    receptacle its goal names."""
    heat = [
        ("PickupObject", MUG, None),
        ("PutObject", MUG, MICROWAVE),
        ("ToggleObjectOn", MICROWAVE, None),
        ("PickupObject", MUG, None),
        ("PutObject", MUG, COUNTER),
    ]
    found, rects = placements_of(tmp_path / "heat", heat, "pick_heat_then_place_in_recep")
    assert found == [(0, 0, 4, tuple(float(v) for v in rects[0]), "CounterTop")]
    two = [
        ("PickupObject", MUG2, None),
        ("PutObject", MUG2, COUNTER),
        ("PickupObject", MUG, None),
        ("PutObject", MUG, COUNTER),
    ]
    found, _ = placements_of(tmp_path / "two", two, "pick_two_obj_and_place")
    assert [f[:3] for f in found] == [(0, 0, 1), (1, 2, 3)]
    movable = [
        ("PickupObject", MUG, None),
        ("PutObject", MUG, PAN),
        ("PickupObject", PAN, None),
        ("PutObject", PAN, COUNTER),
    ]
    found, rects = placements_of(tmp_path / "movable", movable, "pick_and_place_with_movable_recep", mrecep="Pan")
    assert found == [(0, 2, 3, tuple(float(v) for v in rects[2]), "CounterTop")]


def test_movable_receptacle_pair_is_the_receptacle_to_its_last_put(tmp_path):
    """The Mug already in the Pan (only the Pan carried), and the Pan set down first and filled after: either way
    the pair is the Pan from its first pickup to its last put, whatever is put into it after."""
    carried = [("PickupObject", PAN, None), ("PutObject", PAN, COUNTER)]
    found, rects = placements_of(tmp_path / "in", carried, "pick_and_place_with_movable_recep", mrecep="Pan")
    assert found == [(0, 0, 1, tuple(float(v) for v in rects[0]), "CounterTop")]
    filled_after = [*carried, ("PickupObject", MUG, None), ("PutObject", MUG, PAN)]
    found, _ = placements_of(tmp_path / "after", filled_after, "pick_and_place_with_movable_recep", mrecep="Pan")
    assert [(f[0], f[1], f[2], f[4]) for f in found] == [(0, 0, 1, "CounterTop")]


def test_out_of_range_pickup_mask_is_bad_mask(tmp_path):
    traj = make_traj([("PickupObject", APPLE, None, (10, 10, 20, 20)), ("PutObject", APPLE, DESK, (10, 10, 20, 20))])
    traj["plan"]["low_actions"][1]["discrete_action"]["args"]["mask"] = [[89990, 20]]
    with pytest.raises(EpisodeError) as error:
        pair_of(tmp_path, traj)
    assert error.value.reason == "bad_mask" and "traj_data.json" in error.value.message


SIMPLE = [("PickupObject", APPLE, None, (10, 20, 30, 40)), ("PutObject", APPLE, DESK, (50, 60, 120, 90))]


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        (lambda t: "{not json", "bad_json"),
        (lambda t: "[1, 2]", "bad_json"),
        (lambda t: {k: v for k, v in t.items() if k != "plan"}, "no_plan"),
        (lambda t: {**t, "images": []}, "no_plan"),
        (lambda t: {**t, "scene": {}}, "missing_key"),
        (lambda t: {**t, "scene": {"scene_num": "307"}}, "bad_value"),
        (lambda t: {**t, "pddl_params": {**t["pddl_params"], "object_sliced": 0}}, "bad_value"),
        (lambda t: {**t, "turk_annotations": {"anns": []}}, "no_annotations"),
        (lambda t: {**t, "images": t["images"][::-1]}, "bad_value"),  # blocks not contiguous
    ],
)
def test_bad_trajectories_get_reason_codes(tmp_path, damage, reason):
    traj = damage(make_traj(SIMPLE))
    path = write_traj(tmp_path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0", traj)
    with pytest.raises(EpisodeError) as error:
        read_episode(path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0")
    assert error.value.reason == reason and str(path) in error.value.message


def _low(traj, action):
    """The discrete_action.args of the first interaction ``action`` of the plan."""
    return next(a for a in traj["plan"]["low_actions"] if a["api_action"]["action"] == action)["discrete_action"][
        "args"
    ]


def _edited(edit):
    def damage(traj):
        edit(traj)
        return traj

    return damage


# every integer the reader takes, outside its range (two positions per kind): a reject naming the key
@pytest.mark.parametrize(
    ("damage", "reason", "key"),
    [
        (
            _edited(lambda t: _low(t, "PickupObject").update(mask=[[10, 2**63 - 1]])),
            "bad_mask",
            "plan.low_actions[1].discrete_action.args.mask[0]",
        ),
        (
            _edited(lambda t: _low(t, "PutObject").update(mask=[[0, 5], [-(2**63), 1]])),
            "bad_mask",
            "plan.low_actions[3].discrete_action.args.mask[1]",
        ),
        (
            _edited(lambda t: _low(t, "PutObject").update(mask=[[2**64, 1]])),
            "bad_mask",
            "plan.low_actions[3].discrete_action.args.mask[0]",
        ),
        (
            _edited(lambda t: _low(t, "PickupObject").update(mask=[[5, 0]])),
            "bad_mask",
            "plan.low_actions[1].discrete_action.args.mask[0]",
        ),
        (_edited(lambda t: t["images"][3].update(low_idx=2**63 - 1)), "bad_value", "images[3].low_idx"),
        (_edited(lambda t: t["images"][0].update(low_idx=-1)), "bad_value", "images[0].low_idx"),
        (_edited(lambda t: t["scene"].update(scene_num=2**64)), "bad_value", "scene.scene_num"),
        (_edited(lambda t: t["scene"].update(scene_num=-(2**31))), "bad_value", "scene.scene_num"),
        (
            _edited(lambda t: _low(t, "PickupObject").update(bbox=[0, 0, 2**31, 10])),
            "bad_value",
            "plan.low_actions[1].discrete_action.args.bbox[2]",
        ),
        (
            _edited(lambda t: _low(t, "PutObject").update(point=[-1, 4])),
            "bad_value",
            "plan.low_actions[3].discrete_action.args.point[0]",
        ),
        (
            _edited(lambda t: t["turk_annotations"]["anns"][1].update(votes=[1, -(2**63)])),
            "bad_value",
            "turk_annotations.anns[1].votes",
        ),
    ],
)
def test_integers_outside_their_range_are_rejects_naming_the_key(tmp_path, damage, reason, key):
    traj = damage(make_traj(SIMPLE))
    path = write_traj(tmp_path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0", traj)
    with pytest.raises(EpisodeError) as error:
        read_episode(path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0")
    assert error.value.reason == reason and f"{path}: {key} " in error.value.message, error.value.message


@pytest.mark.parametrize("text", ["\u200b\u2060\ufeff", " \u00ad\u200d\u3000 ", "\u202e\u2063"])
@pytest.mark.parametrize("repeat_idx", [0, 1])
def test_instructions_without_a_letter_or_digit_are_rejected(tmp_path, text, repeat_idx):
    traj = make_traj(SIMPLE)
    traj["turk_annotations"]["anns"][repeat_idx]["task_desc"] = text
    path = write_traj(tmp_path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0", traj)
    with pytest.raises(EpisodeError) as error:
        read_episode(path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0")
    assert error.value.reason == "empty_instruction"
    assert f"turk_annotations.anns[{repeat_idx}].task_desc" in error.value.message


def test_instructions_of_any_script_or_fullwidth_digits_are_kept(tmp_path):
    traj = make_traj(SIMPLE)
    for ann, text in zip(traj["turk_annotations"]["anns"], ["\u200b把它放进抽屉", "\uff11"]):  # fullwidth 1
        ann["task_desc"] = text
    path = write_traj(tmp_path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0", traj)
    episode = read_episode(path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0")
    assert [a.task_desc for a in episode.annotations] == ["\u200b把它放进抽屉", "\uff11"]  # kept as written


def test_names_that_are_not_utf8_are_rejects_with_escaped_ids(tmp_path):
    traj = make_traj(SIMPLE)
    good = write_traj(tmp_path, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T0", traj)
    split = os.fsencode(tmp_path / "train")
    bad_trial = split + b"/pick_and_place_simple-Apple-None-Desk-307/trial_T1\xff\xfe"
    bad_task = split + b"/pick_and_place_simple-Caf\xe9-None-Desk-307/trial_T2"
    for folder, task_id in ((bad_trial, "trial_T1"), (bad_task, "trial_T2")):
        os.makedirs(folder)
        with open(folder + b"/traj_data.json", "w") as f:
            json.dump({**traj, "task_id": task_id}, f)
    scans = {s.episode_id: s for s in walk_episodes(tmp_path, ("train",), check_frames=False)}
    assert sorted(scans) == [
        "train/pick_and_place_simple-Apple-None-Desk-307/trial_T0",
        "train/pick_and_place_simple-Apple-None-Desk-307/trial_T1\\xff\\xfe",
        "train/pick_and_place_simple-Caf\\xe9-None-Desk-307/trial_T2",
    ]
    assert scans[f"train/{good.parent.parent.name}/trial_T0"].status == "ok"
    for episode, folder in (("trial_T1\\xff\\xfe", bad_trial), ("Caf\\xe9-None-Desk-307/trial_T2", bad_task)):
        scan = next(s for e, s in scans.items() if e.endswith(episode))
        assert scan.status == "bad_name" and scan.message.startswith(folder.decode("utf-8", "backslashreplace"))
        json.dumps(scan_record(scan), ensure_ascii=False).encode("utf-8")  # every writer takes it


def test_frames_smaller_than_the_masks_are_rejected_and_exact_conversions_read(tmp_path):
    colour = np.random.default_rng(0).integers(0, 256, (300, 300, 3), dtype=np.uint8)
    grey = colour[..., 0]
    files = {
        "grey.jpg": grey,
        "grey.png": grey,
        "opaque.png": np.dstack([colour, np.full((300, 300), 255, np.uint8)]),
        "sixteen.png": colour.astype(np.uint16) * 257,
    }
    for name, image in files.items():
        assert cv2.imwrite(str(tmp_path / name), image)
    assert (load_frame(tmp_path / "sixteen.png") == load_frame(tmp_path / "opaque.png")).all()  # exact: the colours
    assert (load_frame(tmp_path / "grey.png") == grey[..., None]).all()
    assert load_frame(tmp_path / "grey.jpg").shape == (300, 300, 3)
    translucent = np.dstack([colour, np.full((300, 300), 255, np.uint8)])
    translucent[7, 9, 3] = 254
    bad = {
        "one.jpg": np.zeros((1, 1, 3), np.uint8),
        "small.png": np.zeros((299, 299, 3), np.uint8),
        "translucent.png": translucent,
        "sixteen-odd.png": colour.astype(np.uint16) * 257 + 1,
    }
    for name, image in bad.items():
        assert cv2.imwrite(str(tmp_path / name), image)
    for name, reason in [
        ("one.jpg", "bad_frame_size"),
        ("small.png", "bad_frame_size"),
        ("translucent.png", "bad_frame"),
        ("sixteen-odd.png", "bad_frame"),
    ]:
        with pytest.raises(EpisodeError) as error:
            load_frame(tmp_path / name)
        assert error.value.reason == reason and str(tmp_path / name) in error.value.message


# --- layout --------------------------------------------------------------------------------------------------------


def test_find_split_dirs_accepts_the_folder_or_its_parent(tmp_path):
    (tmp_path / "json_2.1.0" / "train").mkdir(parents=True)
    (tmp_path / "json_2.1.0" / "tests_seen").mkdir()
    assert find_split_dirs(tmp_path) == {
        "train": tmp_path / "json_2.1.0" / "train",
        "tests_seen": tmp_path / "json_2.1.0" / "tests_seen",
    }
    assert find_split_dirs(tmp_path / "json_2.1.0")["train"] == tmp_path / "json_2.1.0" / "train"
    (tmp_path / "full_2.1.0" / "train").mkdir(parents=True)
    assert find_split_dirs(tmp_path)["train"] == tmp_path / "full_2.1.0" / "train"  # the one with frames wins
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "json_2.1.0" / "train")):
        find_split_dirs(tmp_path / "json_2.1.0" / "train")


def test_an_unknown_split_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "json_2.1.0" / "train").mkdir(parents=True)
    with pytest.raises(AlfredRootError, match=r"unknown ALFRED split\(s\) \['bogus'\]"):
        list(walk_episodes(tmp_path, ("train", "bogus")))
    assert (
        main(["detector", "train", "--alfred-root", str(tmp_path), "--out", str(tmp_path / "det"), "--splits", "bogus"])
        == 1
    )
    assert capsys.readouterr().err.startswith("alfredfc detector train: error: unknown ALFRED split(s) ['bogus']")


def test_walk_reports_every_episode_with_a_reason(tmp_path):
    root = tmp_path / "json_2.1.0"
    good = "pick_and_place_simple-Apple-None-Desk-307"
    write_traj(root, "train", good, "trial_T1", make_traj(SIMPLE))
    write_traj(root, "train", good, "trial_T2", "{broken")
    (root / "train" / good / "trial_T3").mkdir()
    os.symlink("trial_T4", root / "train" / good / "trial_T4")  # a symlink loop
    write_traj(root, "train", good, "trial_T5", make_traj(SIMPLE, task_type="pick_two_obj_and_place"))
    write_traj(root, "valid_seen", good, "trial_T1", make_traj(SIMPLE))  # same trial id again
    write_traj(
        root, "train", "pick_two_obj_and_place-Apple-None-Desk-307", "trial_T6", make_traj(SIMPLE)
    )  # not selected
    (root / "train" / "README.txt").write_text("not an episode")
    test_file = {"scene": {"scene_num": 1}, "task_id": "trial_T7", "turk_annotations": {"anns": []}}
    (root / "tests_seen" / "trial_T7").mkdir(parents=True)
    (root / "tests_seen" / "trial_T7" / "traj_data.json").write_text(json.dumps(test_file))
    scans = list(walk_episodes(tmp_path, splits=ALL_SPLITS, check_frames=False))
    statuses = {s.episode_id: s.status for s in scans}
    assert statuses == {
        "tests_seen/trial_T7": "no_plan",
        f"train/{good}/trial_T1": "ok",
        f"train/{good}/trial_T2": "bad_json",
        f"train/{good}/trial_T3": "missing_json",
        f"train/{good}/trial_T4": "unreadable",
        f"train/{good}/trial_T5": "task_type_mismatch",
        f"valid_seen/{good}/trial_T1": "duplicate_trial",
    }
    assert [s.episode_id for s in scans] == sorted(statuses)
    ok = scans[1]
    assert ok.pair is not None and ok.traj_sha256 and not ok.frames_present and ok.message == ""
    assert all(s.message for s in scans if s.status != "ok")
    assert [s.status for s in walk_episodes(tmp_path, splits=("train",), check_frames=False)][:1] == ["ok"]


# --- frames --------------------------------------------------------------------------------------------------------


def write_frame(path, size=300, value=(10, 20, 30)):
    path.parent.mkdir(parents=True, exist_ok=True)
    image = np.zeros((size, size, 3), np.uint8)
    image[:] = value  # BGR on disk
    assert cv2.imwrite(str(path), image)


def test_frame_names_map_to_files_on_disk(tmp_path):
    assert frame_file_name("000000047.png", None) == "000000047.jpg"
    assert frame_file_name("000000047.png", tmp_path) == "000000047.jpg"  # nothing there: the download's name
    write_frame(tmp_path / "000000047.png")
    assert frame_file_name("000000047.png", tmp_path) == "000000047.png"
    write_frame(tmp_path / "000000047.jpg")
    assert frame_file_name("000000047.png", tmp_path) == "000000047.jpg"


def test_walk_checks_only_the_two_frames(tmp_path):
    root = tmp_path / "full_2.1.0"
    path = write_traj(root, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T1", make_traj(SIMPLE))
    (scan,) = walk_episodes(tmp_path, check_frames=True)
    assert scan.status == "missing_frame" and "raw_images" in scan.message
    raw = path.parent / "raw_images"
    pair = scan.pair
    write_frame(raw / ("%09d.jpg" % pair.target_image_index))
    write_frame(raw / ("%09d.png" % pair.destination_image_index))  # .png accepted; the rest of raw_images pruned
    (scan,) = walk_episodes(tmp_path, check_frames=True)
    assert scan.status == "ok" and scan.frames_present
    assert scan.pair.destination_image == "%09d.png" % pair.destination_image_index
    assert frame_path(scan.pair.episode, pair.target_image_index) == raw / ("%09d.jpg" % pair.target_image_index)
    (raw / ("%09d.jpg" % pair.target_image_index)).write_bytes(b"")
    (scan,) = walk_episodes(tmp_path, check_frames=True)
    assert scan.status == "bad_frame" and scan.frames_present
    (scan,) = walk_episodes(tmp_path, check_frames=False)
    assert scan.status == "ok"


def test_load_frame(tmp_path):
    write_frame(tmp_path / "a.png", value=(10, 20, 30))
    image = load_frame(tmp_path / "a.png")
    assert image.shape == (300, 300, 3) and image.dtype == np.uint8 and tuple(image[0, 0]) == (30, 20, 10)  # RGB
    write_frame(tmp_path / "big.png", size=600)
    assert load_frame(tmp_path / "big.png").shape == (300, 300, 3)
    cv2.imwrite(str(tmp_path / "wide.png"), np.zeros((300, 400, 3), np.uint8))
    (tmp_path / "empty.jpg").write_bytes(b"")
    (tmp_path / "corrupt.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    for name, reason in [
        ("wide.png", "bad_frame_size"),
        ("empty.jpg", "bad_frame"),
        ("corrupt.jpg", "bad_frame"),
        ("none.jpg", "missing_frame"),
    ]:
        with pytest.raises(EpisodeError) as error:
            load_frame(tmp_path / name)
        assert error.value.reason == reason and name in error.value.message


REAL_FRAMES = sorted((FIXTURES / "alfred-real-frames").rglob("*.[jp][pn]g"))


def _pil_written(tmp_path: Path) -> list[Path]:
    """Frames written by Pillow in the kinds a download may hold: progressive and grey JPEG, 16-bit grey, RGBA and
    palette PNG, a 600x600 replay-sized frame."""
    colour = Image.fromarray(np.random.default_rng(3).integers(0, 256, (300, 300, 3), dtype=np.uint8))
    kinds = {
        "progressive.jpg": (colour, {"progressive": True, "quality": 90}),
        "grey.jpg": (colour.convert("L"), {}),
        "sixteen.png": (Image.fromarray(np.full((300, 300), 257 * 9, np.uint16)), {}),
        "rgba.png": (colour.convert("RGBA"), {}),
        "palette.png": (colour.convert("P"), {}),
        "replay.png": (colour.resize((600, 600)), {}),
    }
    for name, (image, options) in kinds.items():
        image.save(tmp_path / name, **options)
    return [tmp_path / name for name in kinds]


def test_the_header_size_is_pillows_and_the_decoded_size(tmp_path):
    """On the real frames and masks and on Pillow's files, the size read from the header (without decoding) is what
    Pillow's header reader and the decoder say."""
    paths = [*REAL_FRAMES, *_pil_written(tmp_path)]
    assert len(REAL_FRAMES) >= 18
    for path in paths:
        data = path.read_bytes()
        decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED).shape[:2]
        with Image.open(path) as image:
            assert header_size(data, path.suffix) == image.size == decoded[::-1], path
    assert [load_frame(path).shape for path in paths[-6:]] == [(300, 300, 3)] * 6


# (encoded as, the size the header claims): the acceptance's 40000 x 30000 in both kinds, then more lies
LYING_HEADERS = [
    (".png", 40000, 30000),
    (".jpg", 40000, 30000),
    (".png", 30000, 30000),
    (".jpg", 65535, 65535),
    (".png", 2049, 2049),
    (".jpg", 300, 40000),
    (".png", 2**31 - 1, 2**31 - 1),
]


@pytest.mark.parametrize(("extension", "width", "height"), LYING_HEADERS)
def test_a_frame_whose_header_claims_a_huge_size_is_refused_without_decoding(
    tmp_path, monkeypatch, extension, width, height
):
    pixels = np.random.default_rng(width).integers(0, 256, (300, 300, 3), dtype=np.uint8)
    ok, data = cv2.imencode(extension, pixels)
    path = tmp_path / f"lying{extension}"
    path.write_bytes(lying_image(data.tobytes(), width, height))
    assert ok and path.stat().st_size < 300 * 300 * 4 and header_size(path.read_bytes(), extension) == (width, height)

    def decoded(*args):
        raise AssertionError("decoded a frame whose header was refused")

    monkeypatch.setattr(cv2, "imdecode", decoded)
    with pytest.raises(EpisodeError) as error:
        load_frame(path)
    assert error.value.reason == "bad_frame_size", error.value.message
    assert error.value.message.startswith(f"{path}: its header claims {width}x{height}"), error.value.message


def test_a_header_that_tells_the_truth_reads_as_before(tmp_path):
    pixels = np.random.default_rng(1).integers(0, 256, (300, 300, 3), dtype=np.uint8)
    for extension in (".png", ".jpg"):
        data = cv2.imencode(extension, pixels)[1].tobytes()
        (tmp_path / f"a{extension}").write_bytes(data)
        (tmp_path / f"b{extension}").write_bytes(lying_image(data, 300, 300))
        assert (load_frame(tmp_path / f"a{extension}") == load_frame(tmp_path / f"b{extension}")).all()
    (tmp_path / "no-sof.jpg").write_bytes(b"\xff\xd8\xff\xda" + bytes(40) + b"\xff\xd9")
    with pytest.raises(EpisodeError, match="no JPG header giving the image's size") as error:
        load_frame(tmp_path / "no-sof.jpg")
    assert error.value.reason == "bad_frame"


# --- the real files ------------------------------------------------------------------------------------------------


def independent_extraction(traj_path):
    """Pair, frames and boxes from the raw JSON with plain loops and run geometry (no decoded pixels)."""
    data = json.loads(traj_path.read_text())
    pddl = data["pddl_params"]
    wanted = pddl["object_target"] + ("Sliced" if pddl["object_sliced"] else "")

    def type_of(object_id):
        parts = object_id.split("|")
        if len(parts) == 5:
            name = parts[4]
            while name and name[-1].isdigit():
                name = name[:-1]
            return name[:-1] if name.endswith("_") else name
        return parts[0]

    def run_box(runs):
        x1 = y1 = 10**9
        x2 = y2 = -1
        for start, length in runs:
            end = start + length - 1
            first_row, last_row = start // 300, end // 300
            if first_row == last_row:
                cols = (start % 300, end % 300)
            else:
                cols = (0, 299)
            x1, x2 = min(x1, cols[0]), max(x2, cols[1])
            y1, y2 = min(y1, first_row), max(y2, last_row)
        return [float(x1), float(y1), float(x2 + 1), float(y2 + 1)]

    found, holding = None, None
    for low_idx, action in enumerate(data["plan"]["low_actions"]):
        api = action["api_action"]
        if api["action"] == "PickupObject":
            holding = (low_idx, action) if type_of(api["objectId"]) == wanted else None
        elif api["action"] == "PutObject" and holding and holding[1]["api_action"]["objectId"] == api["objectId"]:
            found, holding = (holding, (low_idx, action)), None
    if found is None:
        return None
    (pick_low, pick), (put_low, put) = found
    first = min(k for k, image in enumerate(data["images"]) if image["low_idx"] == pick_low)
    last = max(k for k, image in enumerate(data["images"]) if image["low_idx"] == put_low)
    return {
        "scene": data["scene"]["scene_num"],
        "object_type": type_of(pick["api_action"]["objectId"]),
        "receptacle_type": type_of(put["api_action"]["receptacleObjectId"]),
        "target_image": "%09d.jpg" % first,
        "destination_image": "%09d.jpg" % last,
        "target_box": run_box(pick["discrete_action"]["args"]["mask"]),
        "destination_box": run_box(put["discrete_action"]["args"]["mask"]),
        "n_instructions": len(data["turk_annotations"]["anns"]),
        "parent_target": pddl["parent_target"],
        "sliced": pddl["object_sliced"],
    }


@pytest.mark.slow
@pytest.mark.parametrize(("root", "trajectories", "without_pair"), REAL_ROOTS)
def test_real_episodes_match_an_independent_extraction(root, trajectories, without_pair):
    scans = list(walk_episodes(root, check_frames=False))
    assert len(scans) == trajectories
    no_pair = 0
    for scan in scans:
        expected = independent_extraction(scan.traj_path)
        if expected is None:
            no_pair += 1
            assert scan.status == "no_pickup_put_pair" and expected is None and scan.alfred_split == "train"
            assert scan.episode.object_sliced
            continue
        assert scan.status == "ok", scan.message
        record = scan_record(scan)
        for key in (
            "scene",
            "object_type",
            "receptacle_type",
            "target_image",
            "destination_image",
            "target_box",
            "destination_box",
            "n_instructions",
        ):
            assert record[key] == expected[key], (scan.episode_id, key)
        assert record["receptacle_type"] == expected["parent_target"]
    assert no_pair == without_pair


@pytest.mark.slow
@pytest.mark.parametrize(("root", "trajectories", "without_pair"), REAL_ROOTS)
def test_real_masks_agree_with_point_and_bbox(root, trajectories, without_pair):
    for scan in walk_episodes(root, check_frames=False):
        if scan.pair is None:
            continue
        for interaction, box in ((scan.pair.pickup, scan.pair.target_box), (scan.pair.put, scan.pair.destination_box)):
            mask = decode_rle(interaction.mask_rle)
            x, y = interaction.point
            assert mask[y, x], scan.episode_id
            bx1, by1, bx2, by2 = interaction.bbox  # x2 inclusive, y one row lower than the mask
            assert box == (bx1, by1 - 1, bx2 + 1, by2), scan.episode_id
