"""Turn an EpisodePlan into ALFRED's action sequence, its frames and its traj_data.json content.

Frame counts per low action follow the real files: MoveAhead owns 2 frames, rotations and looks 11,
OpenObject/CloseObject 4, PickupObject/PutObject 15 (5 before the action, 10 after).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from alfredfc.synth import language
from alfredfc.synth.catalog import RECEPTACLE_BY_TYPE
from alfredfc.synth.layout import CANVAS_W, FRAME, VIEW_X, EpisodePlan, Placed, plan_episode
from alfredfc.synth.render import paint_room, paint_things, view_frame

MIN_VISIBLE_FRACTION = 0.25  # of its unheld-view pixels an acted-on object keeps visible; less redraws the episode

NAV_ACTIONS = (  # (api action, discrete action, frames owned)
    ("MoveAhead", "MoveAhead_25", 2),
    ("MoveAhead", "MoveAhead_25", 2),
    ("RotateLeft", "RotateLeft_90", 11),
    ("RotateRight", "RotateRight_90", 11),
    ("LookDown", "LookDown_15", 11),
    ("LookUp", "LookUp_15", 11),
)


@dataclass(frozen=True)
class Shot:
    """One distinct frame: a state of a location's canvas, the crop seen, and whether the agent holds the target."""

    state: str  # 'pick_before', 'pick_after', 'put_closed', 'put_open', 'put_placed'
    crop_x: int
    held: bool


@dataclass(frozen=True)
class LowAction:
    api_action: dict
    discrete_action: str
    high_idx: int
    shots: tuple[Shot, ...]  # one per owned frame
    acts_on: Placed | None = None  # the thing whose pixels in the first frame form the interaction mask


def low_actions(rng: np.random.Generator, plan: EpisodePlan) -> list[LowAction]:
    target, dest = plan.target, plan.put.main
    openable = RECEPTACLE_BY_TYPE[dest.type_name].openable
    before_put = "put_open" if openable else "put_closed"
    actions = navigation_actions(rng, 0, ["pick_before"], held=False)
    pick_shots = still_shots("pick_before", False, 5) + still_shots("pick_after", True, 10)
    actions.append(object_action("PickupObject", target, 1, pick_shots))
    actions += navigation_actions(rng, 2, ["pick_after", "put_closed"], held=True)
    if openable:
        actions.append(
            object_action("OpenObject", dest, 3, still_shots("put_closed", True, 2) + still_shots("put_open", True, 2))
        )
    actions.append(put_action(target, dest, 3, still_shots(before_put, True, 5) + still_shots("put_placed", False, 10)))
    if openable:
        close_shots = still_shots("put_placed", False, 2) + still_shots("put_closed", False, 2)
        actions.append(object_action("CloseObject", dest, 3, close_shots))
    return actions


def object_action(action: str, obj: Placed, high_idx: int, shots: tuple[Shot, ...]) -> LowAction:
    """A low action on one object (PickupObject, OpenObject, ...): its interaction mask is that object's pixels."""
    return LowAction({"action": action, "objectId": obj.object_id}, action, high_idx, shots, obj)


def put_action(obj: Placed, receptacle: Placed, high_idx: int, shots: tuple[Shot, ...]) -> LowAction:
    """ALFRED's PutObject of ``obj`` into ``receptacle``: its interaction mask is the receptacle's pixels."""
    api = {
        "action": "PutObject",
        "forceAction": True,
        "objectId": obj.object_id,
        "placeStationary": True,
        "receptacleObjectId": receptacle.object_id,
    }
    return LowAction(api, "PutObject", high_idx, shots, receptacle)


def still_shots(state: str, held: bool, count: int) -> tuple[Shot, ...]:
    return (Shot(state, VIEW_X, held),) * count


def navigation_actions(rng, high_idx: int, states: list[str], held: bool) -> list[LowAction]:
    """2-5 navigation actions; the last one arrives at the interaction view of the last state's location."""
    count = int(rng.integers(2, 6))
    actions = []
    for k in range(count):
        api, discrete, frames = NAV_ACTIONS[int(rng.integers(len(NAV_ACTIONS)))]
        if high_idx == 0 and k == 0:
            api, discrete, frames = NAV_ACTIONS[4]  # ALFRED's trajectories mostly start by looking down
        state = states[min(k * len(states) // count, len(states) - 1)] if k < count - 1 else states[-1]
        crop = VIEW_X if k == count - 1 else int(rng.integers(0, CANVAS_W - FRAME + 1))
        api_action = {"action": api, "forceAction": True}
        if api == "MoveAhead":
            api_action["moveMagnitude"] = 0.25
        actions.append(LowAction(api_action, discrete, high_idx, (Shot(state, crop, held),) * frames))
    return actions


class FrameRenderer:
    """Renders the shots of one episode: RGB uint8 [300, 300, 3] and int32 labels, each canvas state once over
    one painting of the room (wall and floor do not change between states)."""

    def __init__(self, plan: EpisodePlan):
        self.plan = plan
        self._room = paint_room(plan.room, FRAME, CANVAS_W)
        self._canvas = lru_cache(maxsize=None)(self._render_canvas)

    def shot(self, shot: Shot) -> tuple[np.ndarray, np.ndarray]:
        held = []
        if shot.held:
            look = self.plan.look
            gain = look.held_gain_pick if shot.state.startswith("pick") else look.held_gain_put
            thing = self.plan.target.thing
            held = [replace(thing, box=self.plan.held_box, rgb=tuple(int(min(c * gain, 255)) for c in thing.rgb))]
        return view_frame(self._canvas(shot.state), shot.crop_x, FRAME, held)

    def _render_canvas(self, state: str) -> tuple[np.ndarray, np.ndarray]:
        plan = self.plan
        image, labels = (layer.copy() for layer in self._room)
        if state.startswith("pick"):
            objects = plan.pick.objects + ((plan.target,) if state == "pick_before" else ())
            things = [p.thing for p in plan.pick.furniture + objects]
        else:
            is_open = state in ("put_open", "put_placed") and RECEPTACLE_BY_TYPE[plan.put.main.type_name].openable
            furniture = [
                replace(p.thing, is_open=is_open) if p is plan.put.main else p.thing for p in plan.put.furniture
            ]
            objects = plan.put.objects + ((plan.placed,) if state == "put_placed" else ())
            things = furniture + [p.thing for p in objects]
        paint_things(image, labels, things)
        if state == "put_placed":
            _shade_on_placing(image, labels, plan)
        return image, labels


def _shade_on_placing(image: np.ndarray, labels: np.ndarray, plan: EpisodePlan) -> None:
    """What placing does in real frames: a shadow on the receptacle under and beside the placed object, and a
    patch near the receptacle (glass, metal, marble) whose reflection changes; the label map does not change."""
    look, receptacle = plan.look, plan.put.main.thing.label
    x1, y1, x2, y2 = plan.placed.thing.box
    shadow = np.zeros(labels.shape, np.uint8)
    cv2.ellipse(shadow, ((x1 + x2) // 2, y2), (max((x2 - x1) * 2 // 3, 2), max((y2 - y1) // 4, 2)), 0, 0, 360, 1, -1)
    image[shadow.astype(bool) & (labels == receptacle)] *= look.shadow_gain
    gx1, gy1, gx2, gy2 = look.glare_box
    glare = np.zeros(labels.shape, bool)
    glare[gy1:gy2, gx1:gx2] = True
    near = cv2.dilate(((labels == receptacle) | (labels == plan.placed.thing.label)).astype(np.uint8), _GLARE_GAP)
    image[glare & ~near.astype(bool)] *= look.glare_gain


_GLARE_GAP = np.ones((25, 25), np.uint8)  # real reflection changes lay over 9 px away from the receptacle mask


def draw_episode(
    rng: np.random.Generator, scene_num: int
) -> tuple[EpisodePlan, list[LowAction], FrameRenderer, dict[int, np.ndarray]]:
    """Plan, actions, renderer and interaction masks of one episode, redrawn with the same rng (so still
    deterministic, and unchanged where the first draw passes) while the held target hides an acted-on object."""
    while True:
        plan = plan_episode(rng, scene_num)
        actions = low_actions(rng, plan)
        renderer = FrameRenderer(plan)
        masks = interaction_masks(actions, renderer)
        if masks is not None:
            return plan, actions, renderer, masks


def interaction_masks(actions: list[LowAction], renderer: FrameRenderer) -> dict[int, np.ndarray] | None:
    """Per interaction action index, its object's pixels in the action's first frame; None when the object is
    invisible there or the held target covers more than 1 - MIN_VISIBLE_FRACTION of it (a mask must locate it)."""
    masks = {}
    for index, action in enumerate(actions):
        if action.acts_on is None:
            continue
        label = action.acts_on.thing.label
        _, labels = renderer.shot(action.shots[0])
        _, unheld = renderer.shot(replace(action.shots[0], held=False))
        mask = labels == label
        if not mask.any() or mask.sum() < MIN_VISIBLE_FRACTION * (unheld == label).sum():
            return None
        masks[index] = mask
    return masks


def encode_rle(mask: np.ndarray) -> list[list[int]]:
    """ALFRED's run-length form of a boolean mask: [[start, length], ...] over the row-major flat frame."""
    flat = np.concatenate([[0], mask.reshape(-1).astype(np.int8), [0]])
    changes = np.flatnonzero(np.diff(flat))
    starts, ends = changes[0::2], changes[1::2]
    return [[int(s), int(e - s)] for s, e in zip(starts, ends)]


def interaction_args(mask: np.ndarray) -> dict:
    """``discrete_action.args`` of an interaction: bbox with ALFRED's one-row-lower y, mask, a point on the mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    bbox = [int(cols[0]), int(rows[0]) + 1, int(cols[-1]), int(rows[-1]) + 1]
    ys, xs = np.nonzero(mask)
    centre = ((rows[0] + rows[-1]) / 2, (cols[0] + cols[-1]) / 2)
    nearest = int(np.argmin((ys - centre[0]) ** 2 + (xs - centre[1]) ** 2))
    return {"bbox": bbox, "mask": encode_rle(mask), "point": [int(xs[nearest]), int(ys[nearest])]}


def traj_data(
    rng: np.random.Generator, plan: EpisodePlan, actions: list[LowAction], masks: dict[int, np.ndarray], task_id: str
) -> dict:
    """The traj_data.json content, with the key structure and value types of ALFRED's files."""
    base_type = plan.target.type_name.removesuffix("Sliced")
    images, low = images_and_low_actions(actions, masks)
    high = _high_pddl(plan, base_type)
    scene = traj_scene(rng, plan, plan.pick.objects + plan.put.objects + (plan.target,))
    return {
        "images": images,
        "pddl_params": pddl_params(plan, ""),
        "plan": {"high_pddl": high, "low_actions": low},
        "scene": scene,
        "task_id": task_id,
        "task_type": "pick_and_place_simple",
        "turk_annotations": {"anns": language.annotations(rng, plan)},
    }


def images_and_low_actions(actions: Iterable[LowAction], masks: dict[int, np.ndarray]) -> tuple[list, list]:
    """traj_data's "images" (one per owned frame) and "low_actions" (with the interaction mask's args)."""
    images, low = [], []
    for index, action in enumerate(actions):
        images += [
            {"high_idx": action.high_idx, "image_name": f"{len(images) + k:09d}.png", "low_idx": index}
            for k in range(len(action.shots))
        ]
        args = interaction_args(masks[index]) if index in masks else {}
        low.append(
            {
                "api_action": action.api_action,
                "discrete_action": {"action": action.discrete_action, "args": args},
                "high_idx": action.high_idx,
            }
        )
    return images, low


def pddl_params(plan: EpisodePlan, mrecep_type: str) -> dict:
    return {
        "mrecep_target": mrecep_type,
        "object_sliced": plan.sliced,
        "object_target": plan.target.type_name.removesuffix("Sliced"),
        "parent_target": plan.put.main.type_name,
        "toggle_target": "",
    }


def _high_pddl(plan: EpisodePlan, base_type: str) -> list[dict]:
    """pick_and_place_simple's five high steps: go, pick up, go, put, end."""
    target, source, dest = plan.target, plan.pick.main, plan.put.main
    target_coords = [base_type, alfred_coordinates(target)]
    high = [
        goto_step(0, source, plan.pick.grid),
        {
            "discrete_action": {"action": "PickupObject", "args": [base_type.lower()]},
            "high_idx": 1,
            "planner_action": {
                "action": "PickupObject",
                "coordinateObjectId": target_coords,
                "coordinateReceptacleObjectId": [source.type_name, alfred_coordinates(source)],
                "forceVisible": True,
                "objectId": target.object_id,
            },
        },
        goto_step(2, dest, plan.put.grid),
        {
            "discrete_action": {"action": "PutObject", "args": [base_type.lower(), dest.type_name.lower()]},
            "high_idx": 3,
            "planner_action": {
                "action": "PutObject",
                "coordinateObjectId": target_coords,
                "coordinateReceptacleObjectId": [dest.type_name, alfred_coordinates(dest)],
                "forceVisible": True,
                "objectId": target.object_id,
                "receptacleObjectId": dest.object_id,
            },
        },
        {
            "discrete_action": {"action": "NoOp", "args": []},
            "high_idx": 4,
            "planner_action": {"action": "End", "value": 1},
        },
    ]
    return high


def traj_scene(rng: np.random.Generator, plan: EpisodePlan, movable: Iterable[Placed]) -> dict:
    """The traj_data.json "scene" block, one owner for both episode kinds: the agent's start teleport and the poses
    of the MOVABLE objects in object-id order (each pose draws its name and rotation from RNG)."""
    x, y, z, rotation = plan.agent_start
    poses = [_pose(rng, p) for p in sorted(movable, key=lambda p: p.object_id)]
    return {
        "dirty_and_empty": False,
        "floor_plan": f"FloorPlan{plan.scene_num}",
        "init_action": {
            "action": "TeleportFull",
            "horizon": 30,
            "rotateOnTeleport": True,
            "rotation": rotation,
            "x": x,
            "y": y,
            "z": z,
        },
        "object_poses": poses,
        "object_toggles": [],
        "random_seed": plan.random_seed,
        "scene_num": plan.scene_num,
    }


def goto_step(high_idx: int, to: Placed, grid: tuple[int, int, int, int]) -> dict:
    return {
        "discrete_action": {"action": "GotoLocation", "args": [to.type_name.lower()]},
        "high_idx": high_idx,
        "planner_action": {"action": "GotoLocation", "location": "loc|{}|{}|{}|{}".format(*grid)},
    }


def alfred_coordinates(placed: Placed) -> list[float]:
    """ALFRED's coordinate form of a position: [4x, 4x, 4z, 4z, 4y, 4y]."""
    x, y, z = (float(v * 4.0) for v in placed.world)
    return [x, x, z, z, y, y]


def _pose(rng: np.random.Generator, placed: Placed) -> dict:
    base_type = placed.object_id.split("|")[0]
    name = f"{base_type}_{int(rng.integers(16**8)):08x}"
    x, y, z = (float(v) for v in placed.world)
    return {
        "objectName": name,
        "position": {"x": x, "y": y, "z": z},
        "rotation": {"x": 0.0, "y": float(rng.choice([0.0, 90.0, 180.0, 270.0])), "z": 0.0},
    }
