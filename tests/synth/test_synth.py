"""Synthetic ALFRED roots: schema of the real files, determinism, masks that agree with pixels and instance masks,
instructions true of the scene, and the reader finding exactly what was generated."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import SHARED, needs_shared

from alfredfc.alfred.rle import decode_rle, mask_box
from alfredfc.alfred.trajectory import object_type
from alfredfc.alfred.walk import walk_episodes
from alfredfc.cli import main
from alfredfc.synth import generate_root
from alfredfc.synth.catalog import COLOURS, RECEPTACLES
from alfredfc.synth.episode import (
    MIN_VISIBLE_FRACTION,
    FrameRenderer,
    Shot,
    draw_episode,
    interaction_args,
    interaction_masks,
    low_actions,
)
from alfredfc.synth.layout import plan_episode

REAL = SHARED / "alfred" / "json_2.1.0"
EPISODES = 12


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    assert main(["synth", "--out", str(out), "--episodes", str(EPISODES), "--seed", "7", "--replay-masks"]) == 0
    return out


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    return generate_root(tmp_path_factory.mktemp("synth_api"), EPISODES, seed=7, replay_masks=True)


def _tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_same_seed_same_bytes_other_seed_differs(root, summary, tmp_path):
    assert _tree_digest(root) == _tree_digest(summary.root)
    other = generate_root(tmp_path / "other", 3, seed=8)
    assert {e.episode_id for e in other.episodes}.isdisjoint(e.episode_id for e in summary.episodes)


def test_layout_splits_and_scenes(summary):
    splits = {e.alfred_split for e in summary.episodes}
    assert splits == {"train", "valid_seen", "valid_unseen"}
    scenes = {
        s: {int(e.episode_id.split("/")[1].split("-")[-1]) for e in summary.episodes if e.alfred_split == s}
        for s in splits
    }
    assert scenes["valid_unseen"].isdisjoint(scenes["train"])
    assert scenes["valid_seen"] <= scenes["train"]
    split_file = json.loads((summary.root / "splits" / "oct21.json").read_text())
    for episode in summary.episodes:
        split, task, trial = episode.episode_id.split("/")
        assert {"repeat_idx": 0, "task": f"{task}/{trial}"} in split_file[split]
        frames = sorted((episode.traj_path.parent / "raw_images").iterdir())
        data = json.loads(episode.traj_path.read_text())
        assert [p.name for p in frames] == [f"{k:09d}.jpg" for k in range(len(data["images"]) + 10)]
        assert frames[-1].read_bytes() == frames[len(data["images"]) - 1].read_bytes()
        assert cv2.imread(str(frames[0])).shape == (300, 300, 3)
        assert trial == data["task_id"] and task.split("-")[1] == episode.object_type


def _signatures(node, path: str, into: dict[str, set]) -> None:
    """Per path (list indices as []): the set of local signatures (key -> kind for dicts, element kinds for lists)."""
    kind = lambda v: type(v).__name__
    if isinstance(node, dict):
        into.setdefault(path, set()).add(tuple(sorted((k, kind(v)) for k, v in node.items())))
        for key, value in node.items():
            _signatures(value, f"{path}.{key}", into)
    elif isinstance(node, list):
        into.setdefault(path, set()).add(("list",) + tuple(sorted({kind(v) for v in node})))
        for value in node:
            _signatures(value, f"{path}[]", into)
    else:
        into.setdefault(path, set()).add(kind(node))


@pytest.mark.slow
@needs_shared("alfred/json_2.1.0")
def test_schema_matches_real_files(summary):
    real: dict[str, set] = {}
    always: set[str] | None = None
    for path in sorted(REAL.glob("*/pick_and_place_simple-*/*/traj_data.json")):
        one: dict[str, set] = {}
        _signatures(json.loads(path.read_text()), "", one)
        always = set(one) if always is None else always & set(one)
        for key, value in one.items():
            real.setdefault(key, set()).update(value)
    for episode in summary.episodes:
        ours: dict[str, set] = {}
        _signatures(json.loads(episode.traj_path.read_text()), "", ours)
        assert always <= set(ours), sorted(always - set(ours))
        for key, signatures in ours.items():
            assert signatures <= real.get(key, set()), (episode.episode_id, key, signatures - real.get(key, set()))


def test_type_names_and_object_ids(summary):
    real_receptacles = {r.type_name for r in RECEPTACLES}
    for episode in summary.episodes:
        data = json.loads(episode.traj_path.read_text())
        pddl = data["pddl_params"]
        put = next(a for a in data["plan"]["low_actions"] if a["api_action"]["action"] == "PutObject")["api_action"]
        assert object_type(put["receptacleObjectId"]) == pddl["parent_target"] == episode.receptacle_type
        assert episode.receptacle_type in real_receptacles
        assert object_type(put["objectId"]) == pddl["object_target"] + ("Sliced" if pddl["object_sliced"] else "")


def test_reader_finds_exactly_the_generated_pairs(summary):
    scans = {s.episode_id: s for s in walk_episodes(summary.root)}
    assert set(scans) == {e.episode_id for e in summary.episodes}
    for episode in summary.episodes:
        scan = scans[episode.episode_id]
        assert scan.status == "ok", scan.message
        pair = scan.pair
        assert (pair.target_image, pair.destination_image) == (episode.target_image, episode.destination_image)
        assert tuple(pair.target_box) == episode.target_box and tuple(pair.destination_box) == episode.destination_box
        assert (pair.object_type, pair.receptacle_type) == (episode.object_type, episode.receptacle_type)
        assert len(scan.episode.annotations) == 3


def _instance(episode_dir: Path, index: int, colours: dict) -> dict[str, np.ndarray]:
    """objectId -> boolean 300x300 mask of an instance frame, read the way ALFRED's readers do."""
    frame = cv2.imread(str(episode_dir / "instance_masks" / f"{index:09d}.png"))
    assert frame.shape == (600, 600, 3)
    frame = cv2.resize(frame, (300, 300), interpolation=cv2.INTER_NEAREST)
    masks = {}
    for key, value in colours.items():
        rgb = tuple(int(v) for v in key.strip("()").split(", "))
        masks[value["objectID"]] = (frame == np.asarray(rgb, np.uint8)).all(axis=2)
    return masks


def test_masks_agree_with_instance_masks_and_pixels(summary):
    hiding = 0
    for episode in summary.episodes:
        directory = episode.traj_path.parent
        data = json.loads((directory / "augmented_traj_data.json").read_text())
        colours = data["scene"]["color_to_object_type"]
        first = {}
        last = {}
        for k, image in enumerate(data["images"]):
            first.setdefault(image["low_idx"], k)
            last[image["low_idx"]] = k
        for low_idx, action in enumerate(data["plan"]["low_actions"]):
            args = action["discrete_action"]["args"]
            if "mask" not in args:
                continue
            mask = decode_rle(args["mask"])
            api = action["api_action"]
            acted_on = api["receptacleObjectId"] if api["action"] == "PutObject" else api["objectId"]
            instance = _instance(directory, first[low_idx], colours)
            assert np.array_equal(mask, instance[acted_on]), (episode.episode_id, low_idx)
            x1, y1, x2, y2 = mask_box(mask)
            assert args["bbox"] == [x1, y1 + 1, x2 - 1, y2]  # ALFRED's one-row-lower y, inclusive ends
            assert mask[args["point"][1], args["point"][0]]
            if api["action"] == "PickupObject":
                after = _instance(directory, first[low_idx] + 5, colours)[acted_on]
                assert after.sum() > mask.sum() and not np.array_equal(after, mask)  # gone from its place ...
                rows, cols = np.nonzero(after)
                assert rows.mean() > 150 and 100 < cols.mean() < 200  # ... and held low in the middle of the view
                pixels = (
                    cv2.cvtColor(cv2.imread(str(directory / "raw_images" / episode.target_image)), cv2.COLOR_BGR2RGB)[
                        mask
                    ]
                    .astype(float)
                    .mean(axis=0)
                )
                fact = next(f for f in episode.facts if f.subject == api["objectId"] and f.relation == "colour")
                nearest = min(COLOURS, key=lambda c: np.sum((np.asarray(COLOURS[c]) - pixels) ** 2))
                assert nearest == fact.value, (episode.episode_id, pixels, fact.value)
            if api["action"] == "PutObject":
                held = instance[api["objectId"]]
                placed = _instance(directory, last[low_idx], colours)
                assert held.any() and not (held & mask).any()
                hiding += bool((held & placed[api["receptacleObjectId"]]).any())  # held object hid receptacle pixels
                assert placed[api["objectId"]].any()
                rows, _ = np.nonzero(placed[api["objectId"]])
                assert rows.max() < 290  # resting on the receptacle, not held in front of the camera
    assert hiding >= len(summary.episodes) // 2


def test_instructions_are_true_of_the_scene(summary):
    for episode in summary.episodes:
        data = json.loads((episode.traj_path.parent / "augmented_traj_data.json").read_text())
        colours = data["scene"]["color_to_object_type"]
        pickup = next(a for a in data["plan"]["low_actions"] if a["api_action"]["action"] == "PickupObject")
        index = next(k for k, im in enumerate(data["images"]) if data["plan"]["low_actions"][im["low_idx"]] is pickup)
        masks = _instance(episode.traj_path.parent, index, colours)
        for fact in episode.facts:
            if (
                fact.relation in ("left_of", "right_of")
                and fact.subject in masks
                and masks[fact.subject].any()
                and fact.value in masks
                and masks[fact.value].any()
            ):
                subject_cols = np.nonzero(masks[fact.subject])[1]
                anchor_cols = np.nonzero(masks[fact.value])[1]
                if fact.relation == "left_of":
                    assert subject_cols.max() < anchor_cols.min()
                else:
                    assert subject_cols.min() > anchor_cols.max()
        for ann in data["turk_annotations"]["anns"]:
            assert len(ann["high_descs"]) == 4 and ann["task_desc"].endswith(".")
            colour = next(
                f.value
                for f in episode.facts
                if f.relation == "colour" and f.subject == pickup["api_action"]["objectId"]
            )
            for word in COLOURS:
                if re.search(rf"\b{word}\b", ann["task_desc"]) and word != colour:
                    dest_colour = next(
                        f.value
                        for f in episode.facts
                        if f.relation == "colour" and f.subject != pickup["api_action"]["objectId"]
                    )
                    assert word == dest_colour, (ann["task_desc"], colour, dest_colour)


def test_bad_arguments_are_refused(tmp_path, summary):
    with pytest.raises(ValueError, match="splits"):
        generate_root(tmp_path / "a", 2, seed=1, splits={"test": 1.0})
    with pytest.raises(FileExistsError, match="full_2.1.0"):
        generate_root(summary.root, 1, seed=1)


def test_held_target_never_hides_the_object_acted_on():
    """Seed 11, episode 7 of 100 (scene 316): the first draw puts the dresser drawer wholly behind the held mug,
    which crashed generate_root; the episode is redrawn from the same rng, deterministically."""
    first = np.random.default_rng([11, 3, 7])
    plan = plan_episode(first, 316)
    actions = low_actions(first, plan)
    assert interaction_masks(actions, FrameRenderer(plan)) is None
    opened = next(a for a in actions if a.discrete_action == "OpenObject")
    _, labels = FrameRenderer(plan).shot(opened.shots[0])
    assert not (labels == opened.acts_on.thing.label).any()  # the cause: fully covered, an empty mask

    plan, actions, renderer, masks = draw_episode(np.random.default_rng([11, 3, 7]), 316)
    again = draw_episode(np.random.default_rng([11, 3, 7]), 316)
    assert again[0] == plan and all(np.array_equal(again[3][k], masks[k]) for k in masks)
    assert sorted(masks) == [i for i, a in enumerate(actions) if a.acts_on is not None]
    for index, mask in masks.items():
        shot = actions[index].shots[0]
        _, unheld = renderer.shot(Shot(shot.state, shot.crop_x, held=False))
        assert mask.sum() >= MIN_VISIBLE_FRACTION * (unheld == actions[index].acts_on.thing.label).sum() > 0
        assert interaction_args(mask)["mask"]
