"""Synthetic episodes of the five placement task types besides pick_and_place_simple, with ALFRED's plan shapes.

As in the real files (../shared/alfred/README.md): heat / cool / clean pick the object up, put it into the Microwave /
Fridge / SinkBasin (open, put, close, toggle on and off, open, pick up, close for heat; no toggles for cool; clean
leaves out the faucet toggles, there is no faucet drawn), pick it up again and put it on ``parent_target``; movable
receptacle puts it into ``mrecep_target`` (a Bowl, Pan...) at a third location and carries that to
``parent_target``; pick two fetches two objects of the target type, one after the other, to one receptacle. The
pick location, target and destination are drawn as for pick_and_place_simple (layout.plan_episode).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from alfredfc.synth import catalog, language
from alfredfc.synth.episode import (
    LowAction,
    Shot,
    alfred_coordinates,
    goto_step,
    images_and_low_actions,
    interaction_masks,
    navigation_actions,
    object_action,
    pddl_params,
    put_action,
    still_shots,
    traj_scene,
)
from alfredfc.synth.layout import (
    CANVAS_W,
    FRAME,
    EpisodePlan,
    LabelIds,
    Location,
    Placed,
    draw_held_box,
    draw_location,
    fetched_object,
    placed_object,
    plan_episode,
)
from alfredfc.synth.render import Thing, paint_room, paint_things, view_frame

PICK_TWO = "pick_two_obj_and_place"
MOVABLE = "pick_and_place_with_movable_recep"
APPLIANCES = {
    "pick_heat_then_place_in_recep": ("Microwave", "HeatObject"),
    "pick_cool_then_place_in_recep": ("Fridge", "CoolObject"),
    "pick_clean_then_place_in_recep": ("SinkBasin", "CleanObject"),
}
TASK_TYPES = (PICK_TWO, MOVABLE, *APPLIANCES)
MOVABLE_KINDS = ("Bowl", "Box", "Cup", "Mug", "Pan", "Plate", "Pot")  # mrecep_target types of the real files
# the appliances stand in kitchens; no movable receptacle kind occurs in a bathroom
KITCHEN_ONLY = tuple(APPLIANCES)
NOT_IN_BATHROOMS = (MOVABLE,)


@dataclass(frozen=True)
class TaskEpisode:
    """One drawn episode of a task type: what root.py writes."""

    task_type: str
    base: EpisodePlan  # pick location, target, destination
    mrecep: Placed | None
    actions: tuple[LowAction, ...]
    high: tuple[dict, ...]  # high_pddl
    renderer: TaskRenderer
    masks: dict[int, np.ndarray]
    things: tuple[Placed, ...]  # every labelled thing, each label once


class TaskRenderer:
    """Renders shots of explicit canvas states (things per state, and what is held in it)."""

    def __init__(self, base: EpisodePlan, canvases: dict[str, tuple[Thing, ...]], held: dict[str, tuple[Thing, ...]]):
        self._room = paint_room(base.room, FRAME, CANVAS_W)
        self.canvases, self.held = canvases, held
        self._canvas = lru_cache(maxsize=None)(self._render_canvas)

    def shot(self, shot: Shot) -> tuple[np.ndarray, np.ndarray]:
        held = list(self.held[shot.state]) if shot.held else []
        return view_frame(self._canvas(shot.state), shot.crop_x, FRAME, held)

    def _render_canvas(self, state: str) -> tuple[np.ndarray, np.ndarray]:
        image, labels = (layer.copy() for layer in self._room)
        paint_things(image, labels, list(self.canvases[state]))
        return image, labels


def draw_task(rng: np.random.Generator, scene_num: int, task_type: str) -> TaskEpisode:
    """Redrawn with the same rng until the plan suits the type and every interaction mask locates its object."""
    while True:
        episode = _try_task(rng, scene_num, task_type)
        if episode is not None:
            return episode


@dataclass(frozen=True)
class _Draw:
    """What a task builder draws from: the base plan, the room's kinds, the episode's label ids and its script."""

    rng: np.random.Generator
    base: EpisodePlan
    objects: list[catalog.ObjectKind]
    receptacles: list[catalog.ReceptacleKind]
    ids: LabelIds
    script: _Script

    @property
    def dest_kind(self) -> catalog.ReceptacleKind:
        return catalog.RECEPTACLE_BY_TYPE[self.base.put.main.type_name]


def _try_task(rng, scene_num: int, task_type: str) -> TaskEpisode | None:
    base = plan_episode(rng, scene_num)
    room = catalog.room_of_scene(scene_num)
    ids = LabelIds()
    ids.next = max(p.thing.label for p in _base_things(base)) + 1
    script = _Script(rng, base, {"pick": base.pick, "put": base.put})
    draw = _Draw(
        rng,
        base,
        [o for o in catalog.OBJECTS if room in o.rooms],
        [r for r in catalog.RECEPTACLES if room in r.rooms],
        ids,
        script,
    )
    drawn = TASK_BUILDERS[task_type](draw, task_type)
    if drawn is None:
        return None
    script.end()
    renderer = TaskRenderer(base, script.canvases, script.held)
    masks = interaction_masks(script.actions, renderer)
    if masks is None:
        return None
    return TaskEpisode(
        task_type,
        base,
        drawn[0] if drawn else None,
        tuple(script.actions),
        tuple(script.high),
        renderer,
        masks,
        _labelled_things(base, script),
    )


def _labelled_things(base: EpisodePlan, script: _Script) -> tuple[Placed, ...]:
    """Every thing of the episode with a label, each label once, in label order."""
    via = script.locations.get("via")
    things = _base_things(base) + ((via.furniture + via.objects) if via is not None else ())
    extra = tuple(p for placed in script.here.values() for p in placed)
    labelled = {p.thing.label: p for p in things + extra}
    return tuple(labelled[k] for k in sorted(labelled))


def _appliance_task(draw: _Draw, task_type: str) -> tuple[Placed, ...] | None:
    """Heat, cool or clean: into the appliance, its doors and toggles, out again, then to the destination.
    Each builder returns the episode's movable receptacle (none here), or None where the draw does not suit."""
    rng, base, script = draw.rng, draw.base, draw.script
    appliance, verb = APPLIANCES[task_type]
    kind = catalog.RECEPTACLE_BY_TYPE[appliance]
    target_type = base.target.type_name
    if draw.dest_kind.type_name == appliance or target_type.removesuffix("Sliced") in catalog.NOT_ON.get(appliance, ()):
        return None
    via = draw_location(rng, draw.ids, kind, draw.receptacles, draw.objects)
    inside = placed_object(rng, base.target, via, kind)
    if inside is None:
        return None
    script.locations["via"] = via
    script.fetch(base.target)
    script.goto("via")
    if kind.openable:
        script.interact("OpenObject", via.main, opens=True)
    script.put(base.target, via.main, inside, high=False)
    if kind.openable:
        script.interact("CloseObject", via.main, opens=False)
    if appliance == "Microwave":
        script.interact("ToggleObjectOn", via.main)
        script.interact("ToggleObjectOff", via.main)
    if kind.openable:
        script.interact("OpenObject", via.main, opens=True)
    script.pickup(inside, via.main, high=False)
    if kind.openable:
        script.interact("CloseObject", via.main, opens=False)
    script.high_step(verb, base.target, via.main)
    script.deliver(inside, base.placed)
    return ()


def _pick_two_task(draw: _Draw, task_type: str) -> tuple[Placed, ...] | None:
    """Two objects of the target type, fetched one after the other to one receptacle."""
    rng, base, script = draw.rng, draw.base, draw.script
    if base.sliced:
        return None
    kind = catalog.OBJECT_BY_TYPE[base.target.type_name]
    second = fetched_object(rng, draw.ids, kind, False, replace(base.pick, objects=base.pick.objects + (base.target,)))
    if second is None:
        return None
    second_put = replace(base.put, objects=base.put.objects + (base.placed,))
    second_placed = placed_object(rng, second, second_put, draw.dest_kind)
    if second_placed is None:
        return None
    script.here["pick"].append(second)
    script.fetch(base.target)
    script.deliver(base.target, base.placed)
    script.goto("pick")
    script.pickup(second, base.pick.main)
    script.deliver(second, second_placed)
    return ()


def _movable_task(draw: _Draw, task_type: str) -> tuple[Placed, ...] | None:
    """The object into a movable receptacle (one it fits in) at a third location, that carried to the destination."""
    rng, base, script = draw.rng, draw.base, draw.script
    target_type = base.target.type_name
    size = catalog.OBJECT_BY_TYPE[target_type.removesuffix("Sliced")].size[0]
    kinds = [
        k
        for k in MOVABLE_KINDS
        if k != target_type and any(o.type_name == k for o in draw.objects) and catalog.OBJECT_BY_TYPE[k].size[0] > size
    ]
    if base.sliced or draw.dest_kind.openable or not kinds:
        return None
    sources = [r for r in draw.receptacles if not r.openable and r.style not in ("hanger", "bin")]
    via = draw_location(rng, draw.ids, sources[rng.integers(len(sources))], draw.receptacles, draw.objects)
    mrecep = fetched_object(rng, draw.ids, catalog.OBJECT_BY_TYPE[kinds[rng.integers(len(kinds))]], False, via)
    if mrecep is None:
        return None
    carried = placed_object(rng, mrecep, base.put, draw.dest_kind)
    if carried is None:
        return None
    script.locations["via"] = via
    script.here["via"].append(mrecep)
    inside = _inside(base.target, mrecep.thing.box, mrecep.thing.box, mrecep)
    script.fetch(base.target)
    script.goto("via")
    script.put(base.target, mrecep, inside)
    script.pickup(mrecep, via.main, with_inside=inside)
    script.deliver(mrecep, carried, with_inside=_inside(inside, mrecep.thing.box, carried.thing.box, carried))
    return (mrecep,)


TASK_BUILDERS = {PICK_TWO: _pick_two_task, MOVABLE: _movable_task} | dict.fromkeys(APPLIANCES, _appliance_task)


def _base_things(base: EpisodePlan) -> tuple[Placed, ...]:
    return base.pick.furniture + base.pick.objects + base.put.furniture + base.put.objects + (base.target,)


def _inside(obj: Placed, old: tuple[int, int, int, int], new: tuple[int, int, int, int], holder: Placed) -> Placed:
    """``obj`` standing in a movable receptacle whose box goes from ``old`` to ``new``: smaller than it, at its
    middle, in front of it."""
    w, h = new[2] - new[0], new[3] - new[1]
    ow, oh = obj.thing.box[2] - obj.thing.box[0], obj.thing.box[3] - obj.thing.box[1]
    scale = min(0.6 * w / max(ow, 1), 0.8 * h / max(oh, 1), (w / max(old[2] - old[0], 1)) * 1.0, 1.5)
    iw, ih = max(int(ow * scale), 4), max(int(oh * scale), 4)
    cx, bottom = (new[0] + new[2]) // 2, new[3] - h // 4
    box = (cx - iw // 2, bottom - ih, cx - iw // 2 + iw, bottom)
    return replace(obj, thing=replace(obj.thing, box=box), on=holder.object_id)


class _Script:
    """Builds the low actions, their canvas states and the high_pddl as the agent acts, location by location."""

    def __init__(self, rng, base: EpisodePlan, locations: dict[str, Location]):
        self.rng, self.base, self.locations = rng, base, locations
        self.here: dict[str, list[Placed]] = {"pick": [base.target], "put": [], "via": []}
        self.opened: set[str] = set()  # objectIds of open receptacles
        self.holding: tuple[Thing, ...] = ()
        self.at = "pick"
        self.canvases: dict[str, tuple[Thing, ...]] = {}
        self.held: dict[str, tuple[Thing, ...]] = {}
        self._names: dict[tuple, str] = {}
        self.actions: list[LowAction] = []
        self.high: list[dict] = []

    def state(self, at: str | None = None) -> str:
        at = at or self.at
        location = self.locations[at]
        furniture = tuple(replace(p.thing, is_open=p.object_id in self.opened) for p in location.furniture)
        closed = {
            p.object_id
            for p in location.furniture
            if catalog.RECEPTACLE_BY_TYPE.get(p.type_name, None) is not None
            and catalog.RECEPTACLE_BY_TYPE[p.type_name].openable
            and p.object_id not in self.opened
        }
        extras = tuple(p.thing for p in self.here[at] if p.on not in closed)
        key = (furniture + tuple(p.thing for p in location.objects) + extras, self.holding)
        if key not in self._names:
            self._names[key] = name = f"s{len(self._names)}"
            self.canvases[name], self.held[name] = key
        return self._names[key]

    def goto(self, to: str) -> None:
        high_idx = len(self.high)
        self.actions += navigation_actions(self.rng, high_idx, [self.state(), self.state(to)], held=bool(self.holding))
        self.at = to
        self.high.append(goto_step(high_idx, self.locations[to].main, self.locations[to].grid))

    def fetch(self, obj: Placed) -> None:
        self.goto("pick")
        self.pickup(obj, self.base.pick.main)

    def deliver(self, obj: Placed, placed: Placed, with_inside: Placed | None = None) -> None:
        """Go to the destination and put ``obj`` there (opening and closing it when it opens)."""
        self.goto("put")
        dest = self.base.put.main
        openable = catalog.RECEPTACLE_BY_TYPE[dest.type_name].openable
        if openable:
            self.interact("OpenObject", dest, opens=True)
        self.put(obj, dest, placed, with_inside=with_inside)
        if openable:
            self.interact("CloseObject", dest, opens=False)

    def pickup(self, obj: Placed, source: Placed, high: bool = True, with_inside: Placed | None = None) -> None:
        before = self.state()
        moved = [obj] + ([with_inside] if with_inside else [])
        self.here[self.at] = [p for p in self.here[self.at] if p not in moved]
        held_box = draw_held_box(self.rng, obj.thing.box)
        self.holding = (replace(obj.thing, box=held_box),)
        if with_inside is not None:
            self.holding += (_inside(with_inside, obj.thing.box, held_box, obj).thing,)
        after = self.state()
        shots = still_shots(before, False, 5) + still_shots(after, True, 10)
        self.actions.append(object_action("PickupObject", obj, len(self.high), shots))
        if high:
            self._high_action("PickupObject", obj, source)

    def put(
        self, obj: Placed, receptacle: Placed, placed: Placed, high: bool = True, with_inside: Placed | None = None
    ) -> None:
        before = self.state()
        self.holding = ()
        self.here[self.at] += [placed] + ([with_inside] if with_inside else [])
        after = self.state()
        shots = still_shots(before, True, 5) + still_shots(after, False, 10)
        self.actions.append(put_action(obj, receptacle, len(self.high), shots))
        if high:
            self._high_action("PutObject", obj, receptacle)

    def interact(self, action: str, receptacle: Placed, opens: bool | None = None) -> None:
        before = self.state()
        if opens is True:
            self.opened.add(receptacle.object_id)
        elif opens is False:
            self.opened.discard(receptacle.object_id)
        after = self.state()
        held = bool(self.holding)
        shots = still_shots(before, held, 2) + still_shots(after, held, 2)
        self.actions.append(object_action(action, receptacle, len(self.high), shots))

    def high_step(self, verb: str, obj: Placed, receptacle: Placed) -> None:
        base_type = obj.type_name.removesuffix("Sliced")
        self.high.append(
            {
                "discrete_action": {"action": verb, "args": [base_type.lower()]},
                "high_idx": len(self.high),
                "planner_action": {
                    "action": verb,
                    "coordinateObjectId": [base_type, alfred_coordinates(obj)],
                    "coordinateReceptacleObjectId": [receptacle.type_name, alfred_coordinates(receptacle)],
                    "forceVisible": True,
                    "objectId": receptacle.object_id,
                },
            }
        )

    def _high_action(self, action: str, obj: Placed, receptacle: Placed) -> None:
        base_type = obj.type_name.removesuffix("Sliced")
        args = [base_type.lower()] + ([receptacle.type_name.lower()] if action == "PutObject" else [])
        planner = {
            "action": action,
            "coordinateObjectId": [base_type, alfred_coordinates(obj)],
            "coordinateReceptacleObjectId": [receptacle.type_name, alfred_coordinates(receptacle)],
            "forceVisible": True,
            "objectId": obj.object_id,
        }
        if action == "PutObject":
            planner["receptacleObjectId"] = receptacle.object_id
        self.high.append(
            {"discrete_action": {"action": action, "args": args}, "high_idx": len(self.high), "planner_action": planner}
        )

    def end(self) -> None:
        self.high.append(
            {
                "discrete_action": {"action": "NoOp", "args": []},
                "high_idx": len(self.high),
                "planner_action": {"action": "End", "value": 1},
            }
        )


def task_dir_name(episode: TaskEpisode, scene: int) -> str:
    """``<task_type>-<object_target>-<mrecep_target or None>-<parent_target>-<scene>`` as ALFRED names them."""
    mrecep = episode.mrecep.type_name if episode.mrecep else "None"
    return f"{episode.task_type}-{episode.base.target.type_name}-{mrecep}-{episode.base.put.main.type_name}-{scene}"


def task_traj_data(rng: np.random.Generator, episode: TaskEpisode, task_id: str) -> dict:
    """The traj_data.json content of a task episode, with the key structure of ALFRED's files."""
    plan = episode.base
    images, low = images_and_low_actions(episode.actions, episode.masks)
    scene = traj_scene(rng, plan, [p for p in episode.things if p.on])
    return {
        "images": images,
        "pddl_params": pddl_params(plan, episode.mrecep.type_name if episode.mrecep else ""),
        "plan": {"high_pddl": list(episode.high), "low_actions": low},
        "scene": scene,
        "task_id": task_id,
        "task_type": episode.task_type,
        "turk_annotations": {
            "anns": language.task_annotations(rng, episode.task_type, plan, episode.high, episode.mrecep)
        },
    }
