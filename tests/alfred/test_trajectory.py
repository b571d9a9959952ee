"""The trajectory reader: traj_data.json parsing, the pair (placement) rule on every real action pattern, and the
reject reason of each kind of bad file. Synthetic trajectories follow the real schema (../shared/alfred/README.md;
tests/helpers.py builds them)."""

import json
import os

import cv2
import numpy as np
import pytest
from helpers import (
    APPLE,
    DESK,
    FRIDGE,
    KNIFE,
    SIMPLE,
    SLICE,
    make_traj,
    write_traj,
)

from alfredfc.alfred.frames import load_frame
from alfredfc.alfred.pairs import find_placements
from alfredfc.alfred.summary import scan_record
from alfredfc.alfred.trajectory import object_type, read_episode
from alfredfc.alfred.walk import walk_episodes
from alfredfc.errors import EpisodeError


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
