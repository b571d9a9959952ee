"""Plan one synthetic episode: the room, the pickup and put locations, what stands where, and what is true of it.

Everything is drawn in a canvas wider than a frame (CANVAS_W x FRAME); interaction frames are the crop at VIEW_X,
navigation frames other crops of the same canvas, so the viewpoint is fixed across each interaction block.
An episode's ``Look`` adds what real AI2-THOR frames do (HELD_GAIN ... LARGE_HELD_FRACTION below), so that the
masking benchmark on synthetic roots does not flatter the estimator.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from alfredfc.synth import catalog
from alfredfc.synth.catalog import ObjectKind, ReceptacleKind
from alfredfc.synth.render import Room, Thing, support

FRAME = 300
CANVAS_W = 420
VIEW_X = 60  # crop offset of the interaction view
SLICED_FRACTION = 0.3  # of episodes whose target is sliceable
# What real AI2-THOR frames of ALFRED trajectories show (../shared/alfred-real-pixels) that flat paint does not:
HELD_GAIN = (0.6, 1.4)  # brightness of the held object per view: re-lit in every room and pose (median channel
#                         change 27-48 between the held views of 4 of 5 real trials)
SHADOW_GAIN = (0.85, 0.95)  # the receptacle darkens under and beside a placed object (real: the pixels within
#                            7 px of it that change have a median brightness ratio of 0.86-1.02)
GLARE_GAIN = (0.8, 1.2)  # a patch beside the receptacle (glass, metal, marble) changes brightness on placing
#                         (real: 867 and 1785 px regions of median change 22-23, none on the receptacle mask)
TINY_FRACTION = 0.15  # of placed targets seen tiny (a tomato slice: 50 px)
TINY_SIDE = (6, 10)
LARGE_HELD_FRACTION = 0.3  # of held objects that fill the bottom of the view (a held plate: the bottom half)


@dataclass(frozen=True)
class Placed:
    """A thing with its ALFRED identity."""

    thing: Thing
    object_id: str
    type_name: str  # the objectId type ('AppleSliced' for a slice, 'SinkBasin' for Sink|...|SinkBasin)
    colour: str  # a catalog.COLOURS name
    world: tuple[float, float, float]  # x, y, z in metres
    on: str = ""  # objectId of the furniture it rests on ('' for furniture)


@dataclass(frozen=True)
class Location:
    furniture: tuple[Placed, ...]  # in drawing order; the main piece is among them
    objects: tuple[Placed, ...]  # resting objects, the fetched object excluded
    main: Placed  # the receptacle acted on here
    grid: tuple[int, int, int, int]  # loc|x|z|rotation|horizon of the agent here


@dataclass(frozen=True)
class Fact:
    """Something true of the rendered scene that an instruction may say: ``subject`` is ``relation`` ``value``."""

    subject: str  # objectId
    relation: str  # 'colour', 'left_of', 'right_of', 'on', 'empty', 'larger_than', 'smaller_than'
    value: str  # a colour name, or an objectId


@dataclass(frozen=True)
class Look:
    """The real-frame effects of one episode, drawn from its own rng so the layout's draws stay as they were."""

    held_gain_pick: float  # multiplies the held object's colour in the pickup view
    held_gain_put: float  # ... and in the put view
    shadow_gain: float
    glare_box: tuple[int, int, int, int]  # canvas coordinates, in the interaction view
    glare_gain: float


@dataclass(frozen=True)
class EpisodePlan:
    scene_num: int
    room: Room
    target: Placed  # where it rests before the pickup
    placed: Placed  # where it rests after the put
    held_box: tuple[int, int, int, int]  # in frame coordinates
    pick: Location
    put: Location
    sliced: bool
    facts: tuple[Fact, ...]
    agent_start: tuple[float, float, float, int]  # x, y, z, rotation
    random_seed: int
    look: Look


def plan_episode(rng: np.random.Generator, scene_num: int) -> EpisodePlan:
    room_kind = catalog.room_of_scene(scene_num)
    objects = [o for o in catalog.OBJECTS if room_kind in o.rooms]
    receptacles = [r for r in catalog.RECEPTACLES if room_kind in r.rooms]
    target_kind = objects[rng.integers(len(objects))]
    sources = [r for r in receptacles if not r.openable and r.style not in ("hanger", "bin")]
    destinations = [r for r in receptacles if target_kind.type_name not in catalog.NOT_ON.get(r.type_name, ())]
    source_kind = sources[rng.integers(len(sources))]
    dest_kind = destinations[rng.integers(len(destinations))]
    sliced = target_kind.type_name in catalog.SLICEABLE and rng.random() < SLICED_FRACTION
    room = Room(_muted(rng), _muted(rng), int(rng.integers(90, 130)), int(rng.integers(2**31)))
    ids = LabelIds()

    pick = draw_location(rng, ids, source_kind, receptacles, objects)
    target = fetched_object(rng, ids, target_kind, sliced, pick)
    if target is None:  # no room on the source furniture: drop its distractors and retry there
        pick = replace(pick, objects=tuple(o for o in pick.objects if o.on != pick.main.object_id))
        target = fetched_object(rng, ids, target_kind, sliced, pick)
    put = draw_location(rng, ids, dest_kind, receptacles, objects)
    placed = placed_object(rng, target, put, dest_kind)
    if placed is None:
        put = replace(put, objects=tuple(o for o in put.objects if o.on != put.main.object_id))
        placed = placed_object(rng, target, put, dest_kind)
    held_box = draw_held_box(rng, target.thing.box)
    facts = _facts(target, pick, put)
    start = (
        round(float(rng.uniform(-3, 3)) * 4) / 4,
        0.9009992,
        round(float(rng.uniform(-3, 3)) * 4) / 4,
        int(rng.integers(4)) * 90,
    )
    random_seed = int(rng.integers(2**32))
    look_rng = np.random.default_rng([random_seed, 1])
    if look_rng.random() < TINY_FRACTION:
        placed = replace(placed, thing=replace(placed.thing, box=_tiny(look_rng, placed.thing.box)))
    if look_rng.random() < LARGE_HELD_FRACTION:
        large = _large_held_box(look_rng, target.thing.box)
        x1, _y1, x2, y2 = put.main.thing.box
        if large[1] >= y2 or large[2] <= x1 - VIEW_X or large[0] >= x2 - VIEW_X:  # below or beside the receptacle
            held_box = large  # (else it would cut the receptacle out of the held view, where its mask is taken)
    return EpisodePlan(
        scene_num, room, target, placed, held_box, pick, put, sliced, facts, start, random_seed, _look(look_rng)
    )


def _look(rng: np.random.Generator) -> Look:
    w, h = int(rng.integers(20, 80)), int(rng.integers(20, 80))
    gx, gy = VIEW_X + int(rng.integers(0, FRAME - w)), int(rng.integers(0, FRAME - h))
    return Look(
        float(rng.uniform(*HELD_GAIN)),
        float(rng.uniform(*HELD_GAIN)),
        float(rng.uniform(*SHADOW_GAIN)),
        (gx, gy, gx + w, gy + h),
        float(rng.uniform(*GLARE_GAIN)),
    )


def _tiny(rng: np.random.Generator, box: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """The placed target far from the camera: a few pixels, standing where it stood."""
    side = int(rng.integers(TINY_SIDE[0], TINY_SIDE[1] + 1))
    cx = (box[0] + box[2]) // 2
    return cx - side // 2, box[3] - side, cx - side // 2 + side, box[3]


def _large_held_box(rng: np.random.Generator, box: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """A held object near the camera that fills the bottom of the view and is cut by the frame's lower edge."""
    w, h = box[2] - box[0], box[3] - box[1]
    width = int(rng.uniform(170, 260))
    height = min(max(width * h // max(w, 1), 60), 170)
    cx = FRAME // 2 + int(rng.integers(-20, 21))
    bottom = FRAME + int(rng.integers(0, 40))
    return cx - width // 2, bottom - height, cx - width // 2 + width, bottom


class LabelIds:
    """Hands out label ids (2, 3, ...) for one episode."""

    def __init__(self):
        self.next = 2

    def take(self) -> int:
        self.next += 1
        return self.next - 1


def _muted(rng: np.random.Generator) -> tuple[int, int, int]:
    base = rng.uniform(90, 210)
    return tuple(int(np.clip(base + rng.uniform(-35, 35), 0, 255)) for _ in range(3))


def _object_id(rng: np.random.Generator, type_name: str, suffix: str = "") -> tuple[str, tuple[float, float, float]]:
    world = tuple(float(np.round(rng.uniform(-4.0, 4.0), 6)) for _ in range(3))
    world = (world[0], abs(world[1]) / 2.0, world[2])
    text = "|".join(f"{v:+06.2f}" for v in world)
    return f"{type_name}|{text}{suffix}", world


def _colour(rng: np.random.Generator, avoid: set[str]) -> str:
    names = [c for c in catalog.COLOURS if c not in avoid]
    return names[rng.integers(len(names))]


def _tint(rng: np.random.Generator, colour: str) -> tuple[int, int, int]:
    rgb = np.asarray(catalog.COLOURS[colour], np.float32) * rng.uniform(0.92, 1.05)
    return tuple(int(v) for v in np.clip(rgb + rng.uniform(-8, 8, 3), 0, 255))


def _furniture(
    rng, ids: LabelIds, kind: ReceptacleKind, centre_x: int, floor_y: int, avoid_colours: set[str]
) -> Placed:
    scale = rng.uniform(1.0, 1.35)
    w, h = min(int(kind.size[0] * scale), 250), min(int(kind.size[1] * scale), 250)
    bottom = floor_y if kind.style not in ("hanger", "microwave") else int(rng.integers(150, 190))
    box = (centre_x - w // 2, bottom - h, centre_x + w // 2, bottom)
    colour = _colour(rng, avoid_colours)
    suffix = f"|{kind.type_name}" if kind.id_type else ""
    object_id, world = _object_id(rng, kind.id_type or kind.type_name, suffix)
    thing = Thing(ids.take(), kind.style, box, _tint(rng, colour), int(rng.integers(3)), int(rng.integers(2**31)))
    return Placed(thing, object_id, kind.type_name, colour, world)


def draw_location(rng, ids: LabelIds, main_kind: ReceptacleKind, receptacles, objects) -> Location:
    """A main piece in the middle of the view, 0-2 side pieces (maybe one of the main's type), objects on them."""
    floor_y = int(rng.integers(268, 296))
    main_x = VIEW_X + FRAME // 2 + int(rng.integers(-40, 41))
    main = _furniture(rng, ids, main_kind, main_x, floor_y, set())
    pieces = [main]
    side_kinds = [r for r in receptacles if r.style not in ("hanger", "microwave")]
    for side in (-1, 1):
        if rng.random() < 0.3:
            continue
        kind = (
            main_kind
            if rng.random() < 0.35 and main_kind.style not in ("hanger", "microwave")
            else side_kinds[rng.integers(len(side_kinds))]
        )
        w = min(int(kind.size[0] * rng.uniform(1.0, 1.35)), 250)
        edge = main.thing.box[0] if side < 0 else main.thing.box[2]
        centre = edge + side * (w // 2 + int(rng.integers(8, 30)))
        piece = _furniture(
            rng, ids, kind, centre, floor_y - int(rng.integers(10, 40)), {main.colour} if kind is main_kind else set()
        )
        pieces.insert(0, piece)  # side pieces stand further back: drawn first
    if main_kind.type_name == "Microwave":  # a microwave stands on a counter
        x1, _, x2, y2 = main.thing.box
        counter_kind = catalog.RECEPTACLE_BY_TYPE["CounterTop"]
        counter = _furniture(rng, ids, counter_kind, (x1 + x2) // 2, floor_y, set())
        cx1, _cy1, cx2, cy2 = counter.thing.box
        counter = replace(counter, thing=replace(counter.thing, box=(min(cx1, x1 - 20), y2, max(cx2, x2 + 20), cy2)))
        pieces.insert(len(pieces) - 1, counter)
    resting: list[Placed] = []
    for piece in pieces:
        if catalog.RECEPTACLE_BY_TYPE[piece.type_name].openable or piece.thing.form in ("hanger", "microwave"):
            continue
        count = int(rng.integers(0, 4)) if piece is main else int(rng.integers(0, 3))
        for _ in range(count):
            kind = objects[rng.integers(len(objects))]
            obj = _resting(rng, ids, kind, piece, resting, f"{kind.type_name}", set())
            if obj is not None:
                resting.append(obj)
    grid = (
        int(rng.integers(-9, 10)),
        int(rng.integers(-9, 10)),
        int(rng.integers(4)),
        int(rng.choice([0, 15, 30, 45, 60])),
    )
    return Location(tuple(pieces), tuple(resting), main, grid)


def _resting(
    rng,
    ids: LabelIds,
    kind: ObjectKind,
    on: Placed,
    others: list[Placed],
    type_name: str,
    avoid_colours: set[str],
    shape: str | None = None,
    suffix: str = "",
) -> Placed | None:
    """An object of ``kind`` standing on ``on`` with a free slot among ``others``; None when there is no room."""
    scale = rng.uniform(1.3, 2.0)
    w, h = max(int(kind.size[0] * scale), 8), max(int(kind.size[1] * scale), 8)
    if shape == "slice":
        w, h = max(w * 2 // 3, 10), max(h * 2 // 3, 10)
    row, lo, hi = support(on.thing.form, on.thing.box, False)
    if w > hi - lo - 16:  # too long for this furniture: a smaller one of its kind
        w, h = max(hi - lo - 16, 8), max(h * (hi - lo - 16) // w, 6)
    taken = sorted((o.thing.box[0], o.thing.box[2]) for o in others if o.on == on.object_id)
    free = [(a, b) for a, b in _gaps(lo, hi, taken) if b - a >= w + 8]
    if not free:
        return None
    a, b = free[rng.integers(len(free))]
    x1 = int(rng.integers(a + 4, b - w - 4 + 1))
    box = (x1, row - h, x1 + w, row)
    colour = _colour(rng, avoid_colours)
    object_id, world = _object_id(rng, kind.type_name, suffix)
    thing = Thing(
        ids.take(), shape or kind.shape, box, _tint(rng, colour), int(rng.integers(3)), int(rng.integers(2**31))
    )
    return Placed(thing, object_id, type_name, colour, world, on.object_id)


def _gaps(lo: int, hi: int, taken: list[tuple[int, int]]) -> list[tuple[int, int]]:
    gaps, start = [], lo
    for a, b in taken:
        if a > start:
            gaps.append((start, a))
        start = max(start, b)
    if hi > start:
        gaps.append((start, hi))
    return gaps


def _in_view(piece: Placed) -> Placed:
    """The piece cut to the interaction view (4 px inside its edges): where an object is taken from or put."""
    x1, y1, x2, y2 = piece.thing.box
    box = (max(x1, VIEW_X + 4), y1, min(x2, VIEW_X + FRAME - 4), y2)
    return replace(piece, thing=replace(piece.thing, box=box))


def fetched_object(rng, ids: LabelIds, kind: ObjectKind, sliced: bool, pick: Location) -> Placed | None:
    """The target on the main source piece, inside the interaction view, coloured unlike its same-type twins."""
    main = pick.main
    same_type = {o.colour for o in pick.objects if o.type_name == kind.type_name}
    view_main = _in_view(main)
    suffix = f"|{kind.type_name}Sliced_1" if sliced else ""
    type_name = f"{kind.type_name}Sliced" if sliced else kind.type_name
    target = _resting(
        rng,
        ids,
        kind,
        view_main,
        list(pick.objects),
        type_name,
        same_type,
        shape="slice" if sliced else None,
        suffix=suffix,
    )
    if target is None:
        return None
    return replace(target, on=main.object_id)


def placed_object(rng, target: Placed, put: Location, kind: ReceptacleKind) -> Placed | None:
    """The target resting on (or in) the destination after the put: same identity, same look, new place."""
    main = put.main
    is_open = kind.openable
    view_main = _in_view(main)
    w, h = target.thing.box[2] - target.thing.box[0], target.thing.box[3] - target.thing.box[1]
    row, lo, hi = support(main.thing.form, view_main.thing.box, is_open)
    taken = sorted((o.thing.box[0], o.thing.box[2]) for o in put.objects if o.on == main.object_id)
    free = [(a, b) for a, b in _gaps(max(lo, VIEW_X + 4), min(hi, VIEW_X + FRAME - 4), taken) if b - a >= w + 4]
    if not free:
        if taken:
            return None
        w = max(min(w, hi - lo - 4), 6)
        free = [(lo, hi)]
    a, b = free[rng.integers(len(free))]
    x1 = int(rng.integers(a + 2, max(b - w - 2, a + 2) + 1))
    if is_open:
        h = max(min(h, row - main.thing.box[1] - 10), 6)
    box = (x1, row - h, x1 + w, row)
    return replace(target, thing=replace(target.thing, box=box), on=main.object_id)


def draw_held_box(rng, box: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """Held objects float large in the lower middle of the view, as in ALFRED's frames after a pickup."""
    w, h = box[2] - box[0], box[3] - box[1]
    scale = max(rng.uniform(80, 110) / max(w, h), 1.3)  # nearer the camera than anything in the room
    w, h = min(max(int(w * scale), 12), 200), min(max(int(h * scale), 12), 160)
    cx = FRAME // 2 + int(rng.integers(-15, 16))
    bottom = FRAME - int(rng.integers(4, 20))
    return cx - w // 2, bottom - h, cx - w // 2 + w, bottom


def _facts(target: Placed, pick: Location, put: Location) -> tuple[Fact, ...]:
    """What the instructions may say, each checked on the plan's geometry."""
    facts = [
        Fact(target.object_id, "colour", target.colour),
        Fact(target.object_id, "on", pick.main.object_id),
        Fact(put.main.object_id, "colour", put.main.colour),
    ]
    type_counts = {}
    for obj in pick.objects:
        type_counts[obj.type_name] = type_counts.get(obj.type_name, 0) + 1
    tx1, _, tx2, _ = target.thing.box
    for obj in pick.objects:
        ox1, _, ox2, _ = obj.thing.box
        in_view = ox1 >= VIEW_X and ox2 <= VIEW_X + FRAME
        if (
            obj.on != pick.main.object_id
            or type_counts[obj.type_name] != 1
            or obj.type_name == target.type_name
            or not in_view
        ):
            continue
        if ox1 >= tx2 + 2:
            facts.append(Fact(target.object_id, "left_of", obj.object_id))
        elif ox2 + 2 <= tx1:
            facts.append(Fact(target.object_id, "right_of", obj.object_id))
    dest = put.main
    if not any(o.on == dest.object_id for o in put.objects):
        facts.append(Fact(dest.object_id, "empty", ""))
    for other in put.furniture:
        if other is dest or other.type_name != dest.type_name:
            continue
        area = _area(dest.thing.box) / max(_area(other.thing.box), 1)
        if area > 1.2:
            facts.append(Fact(dest.object_id, "larger_than", other.object_id))
        elif area < 1 / 1.2:
            facts.append(Fact(dest.object_id, "smaller_than", other.object_id))
        if dest.thing.box[2] <= other.thing.box[0]:
            facts.append(Fact(dest.object_id, "left_of", other.object_id))
        elif other.thing.box[2] <= dest.thing.box[0]:
            facts.append(Fact(dest.object_id, "right_of", other.object_id))
    return tuple(facts)


def _area(box: tuple[int, int, int, int]) -> int:
    return (box[2] - box[0]) * (box[3] - box[1])
