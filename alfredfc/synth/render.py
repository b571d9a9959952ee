"""Paint synthetic rooms with numpy/cv2: every thing is a few filled parts, shaded and textured.

Each paint call writes the colour image and a label map with the same part masks, so the interaction masks and
instance masks taken from the label map agree with the pixels by construction (painter's order = occlusion).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

Part = tuple  # ('rect', x1, y1, x2, y2, shade) | ('ellipse', cx, cy, ax, ay, shade) | ('poly', points, shade)

OBJECT_SHAPES = ("round", "disc", "box", "flat", "long", "tall", "bottle", "dish", "loaf", "slice")
FURNITURE_STYLES = (
    "table",
    "counter",
    "cabinet",
    "drawer",
    "fridge",
    "microwave",
    "seat",
    "basin",
    "bin",
    "stove",
    "toilet",
    "hanger",
    "shelf",
)
WALL, FLOOR = 0, 1  # label ids of the background; things get ids from 2 on


@dataclass(frozen=True)
class Thing:
    """One drawable thing in a canvas: a piece of furniture (style) or an object (shape)."""

    label: int
    form: str  # an OBJECT_SHAPES or FURNITURE_STYLES name
    box: tuple[int, int, int, int]  # x1, y1, x2, y2 (exclusive) of its closed/resting outline in the canvas
    rgb: tuple[int, int, int]
    texture: int  # 0 smooth, 1 grain noise, 2 stripes
    seed: int  # of its texture noise
    is_open: bool = False


@dataclass(frozen=True)
class Room:
    wall_rgb: tuple[int, int, int]
    floor_rgb: tuple[int, int, int]
    horizon: int  # row where the floor starts
    seed: int


def object_parts(form: str, box: tuple[int, int, int, int]) -> list[Part]:
    x1, y1, x2, y2 = box
    w, h = x2 - x1, y2 - y1
    cx, cy = (x1 + x2) // 2, (y1 + y2) // 2
    if form == "round":
        return [("ellipse", cx, cy, w // 2, h // 2, 1.0), ("ellipse", cx - w // 5, cy - h // 5, w // 6, h // 6, 1.25)]
    if form == "disc":
        return [("ellipse", cx, cy, w // 2, h // 2, 1.0), ("ellipse", cx, cy, max(w // 8, 1), max(h // 6, 1), 0.7)]
    if form == "box":
        t = max(h // 4, 2)
        return [("rect", x1, y1 + t, x2, y2, 0.95), ("poly", [(x1, y1 + t), (x1 + t, y1), (x2, y1), (x2, y1 + t)], 1.2)]
    if form == "flat":
        return [("rect", x1, y1, x2, y2, 1.0), ("rect", x1, y1, x2, y1 + max(h // 3, 1), 1.2)]
    if form == "long":
        head = max(w // 4, 3) if w >= h else max(h // 4, 3)
        if w >= h:
            return [
                ("rect", x1, cy - max(h // 4, 1), x2 - head, cy + max(h // 4, 1), 0.9),
                ("ellipse", x2 - head // 2, cy, head // 2, h // 2, 1.05),
            ]
        return [
            ("rect", cx - max(w // 5, 1), y1 + head, cx + max(w // 5, 1), y2, 0.9),
            ("ellipse", cx, y1 + head // 2, w // 2, head // 2, 1.05),
        ]
    if form == "tall":
        top = max(h // 6, 2)
        return [("rect", x1, y1 + top // 2, x2, y2, 1.0), ("ellipse", cx, y1 + top // 2, w // 2, top // 2, 1.25)]
    if form == "bottle":
        neck = h * 2 // 5
        return [
            ("rect", x1, y1 + neck, x2, y2, 1.0),
            ("rect", cx - max(w // 5, 1), y1 + 2, cx + max(w // 5, 1), y1 + neck + 1, 0.85),
            ("rect", cx - max(w // 4, 1), y1, cx + max(w // 4, 1), y1 + 3, 0.6),
        ]
    if form == "dish":
        rim = max(h // 3, 2)
        return [
            ("ellipse", cx, y1 + rim, w // 2, h - rim, 0.9),
            ("rect", x1, y1, x2, y1 + rim, 0.9),
            ("ellipse", cx, y1 + rim // 2, w // 2, rim // 2 + 1, 1.2),
        ]
    if form == "loaf":
        return [("rect", x1, cy, x2, y2, 0.95), ("ellipse", cx, cy, w // 2, h // 2, 1.1)]
    if form == "slice":
        return [("poly", [(x1, y2), (x2, y2), (cx, y1)], 1.0), ("rect", x1, y2 - max(h // 5, 1), x2, y2, 1.3)]
    raise ValueError(f"unknown object shape {form!r}")


def furniture_parts(style: str, box: tuple[int, int, int, int], is_open: bool) -> list[Part]:
    x1, y1, x2, y2 = box
    w, h = x2 - x1, y2 - y1
    cx = (x1 + x2) // 2
    slab = max(h // 10, 6)
    if style == "table":
        leg = max(w // 18, 5)
        return [
            ("rect", x1 + 4, y1 + slab, x1 + 4 + leg, y2, 0.75),
            ("rect", x2 - 4 - leg, y1 + slab, x2 - 4, y2, 0.75),
            ("rect", x1, y1, x2, y1 + slab, 1.1),
        ]
    if style in ("counter", "stove"):
        return _counter_parts(style, box, slab)
    if style in ("cabinet", "drawer", "fridge", "microwave"):
        return _case_parts(style, box, is_open)
    if style == "seat":
        back = h * 11 // 20
        arm = max(w // 10, 8)
        return [
            ("rect", x1 + arm // 2, y1, x2 - arm // 2, y1 + back, 0.8),
            ("rect", x1, y1 + back, x2, y2, 1.0),
            ("rect", x1, y1 + back // 2, x1 + arm, y2, 0.9),
            ("rect", x2 - arm, y1 + back // 2, x2, y2, 0.9),
        ]
    if style == "basin":
        return [
            ("rect", x1, y1 + h // 4, x2, y2, 0.85),
            ("ellipse", cx, y1 + h // 4, w // 2, h // 4, 1.15),
            ("ellipse", cx, y1 + h // 4, w // 2 - 8, h // 4 - 5, 0.55),
        ]
    if style == "bin":
        return [
            ("poly", [(x1, y1), (x2, y1), (x2 - w // 8, y2), (x1 + w // 8, y2)], 0.9),
            ("rect", x1, y1, x2, y1 + 5, 1.15),
        ]
    if style == "toilet":
        return [
            ("rect", x1 + w // 8, y1, x2 - w // 8, y1 + h * 2 // 5, 1.0),
            ("ellipse", cx, y1 + h * 3 // 5, w // 2, h // 6, 1.1),
            ("rect", cx - w // 5, y1 + h * 3 // 5, cx + w // 5, y2, 0.9),
        ]
    if style == "hanger":
        return [("rect", x1, y1, x1 + 6, y2, 0.8), ("rect", x1, y1 + h // 2 - 3, x2, y1 + h // 2 + 3, 1.0)]
    if style == "shelf":
        return [("rect", x1, y1, x1 + 6, y2, 0.8), ("rect", x2 - 6, y1, x2, y2, 0.8)] + [
            ("rect", x1, y1 + k * (h - 6) // 2, x2, y1 + k * (h - 6) // 2 + 6, 1.1) for k in range(3)
        ]
    raise ValueError(f"unknown furniture style {style!r}")


def _counter_parts(style: str, box: tuple[int, int, int, int], slab: int) -> list[Part]:
    """A counter (a stove with two hobs): a top slab over a front with one seam."""
    x1, y1, x2, y2 = box
    w, cx = x2 - x1, (x1 + x2) // 2
    parts = [
        ("rect", x1 + 3, y1 + slab, x2 - 3, y2, 0.85),
        ("rect", x1, y1, x2, y1 + slab, 1.15),
        ("rect", cx - 1, y1 + slab + 4, cx + 1, y2 - 4, 0.6),
    ]
    if style == "stove":
        parts += [
            ("ellipse", x1 + w // 4, y1 + slab + 14, w // 9, 6, 0.25),
            ("ellipse", x2 - w // 4, y1 + slab + 14, w // 9, 6, 0.25),
        ]
    return parts


def _case_parts(style: str, box: tuple[int, int, int, int], is_open: bool) -> list[Part]:
    """A closed box with doors (cabinet, fridge, microwave) or drawers; open, its interior and the swung door."""
    x1, y1, x2, y2 = box
    w, h, cx = x2 - x1, y2 - y1, (x1 + x2) // 2
    parts = [("rect", x1, y1, x2, y2, 0.9)]
    inner = interior(style, box)
    if is_open:
        door_w = max(w // 4, 10)
        parts += [("rect", *inner, 0.35), ("rect", x1 - door_w, y1 + 2, x1, y2 - 2, 1.05)]
    elif style == "drawer":
        parts += [("rect", x1 + 4, y1 + k * h // 3 + 3, x2 - 4, y1 + (k + 1) * h // 3 - 3, 1.05) for k in range(3)]
        parts += [
            ("rect", cx - 8, y1 + k * h // 3 + h // 6 - 2, cx + 8, y1 + k * h // 3 + h // 6 + 2, 0.5) for k in range(3)
        ]
    elif style == "fridge":
        parts += [
            ("rect", x1 + 3, y1 + 3, x2 - 3, y1 + h // 3 - 2, 1.05),
            ("rect", x1 + 3, y1 + h // 3 + 2, x2 - 3, y2 - 3, 1.05),
            ("rect", x2 - 14, y1 + h // 3 + 12, x2 - 9, y1 + h // 3 + 60, 0.5),
        ]
    elif style == "microwave":
        parts += [("rect", *inner, 0.3), ("rect", x2 - w // 5 + 4, y1 + 8, x2 - 6, y2 - 8, 1.1)]
    else:
        parts += [
            ("rect", *inner, 1.05),
            ("rect", inner[2] - 10, (y1 + y2) // 2 - 6, inner[2] - 6, (y1 + y2) // 2 + 6, 0.5),
        ]
    return parts


def interior(style: str, box: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """Inside of an openable piece: what an open door shows and where put objects rest."""
    x1, y1, x2, y2 = box
    w, h = x2 - x1, y2 - y1
    if style == "microwave":
        return x1 + 8, y1 + 8, x2 - w // 5, y2 - 8
    if style == "fridge":
        return x1 + 6, y1 + h // 3, x2 - 6, y2 - 8
    return x1 + 6, y1 + 6, x2 - 6, y2 - 6


def support(style: str, box: tuple[int, int, int, int], is_open: bool) -> tuple[int, int, int]:
    """(row, first col, last col) of the line objects rest on (their bottom row) for a furniture piece."""
    x1, y1, x2, y2 = box
    w, h = x2 - x1, y2 - y1
    if is_open and style in ("cabinet", "drawer", "fridge", "microwave"):
        ix1, _iy1, ix2, iy2 = interior(style, box)
        return iy2 - 2, ix1 + 3, ix2 - 3
    if style == "seat":
        return y1 + h * 11 // 20 + 6, x1 + max(w // 10, 8) + 2, x2 - max(w // 10, 8) - 2
    if style == "basin":
        return y1 + h // 4 + 4, x1 + w // 4, x2 - w // 4
    if style == "toilet":
        return y1 + 2, x1 + w // 8 + 2, x2 - w // 8 - 2
    if style == "hanger":
        return y1 + h // 2 + 3 + 18, x1 + 10, x2
    if style == "shelf":
        return y1 + (h - 6) // 2, x1 + 8, x2 - 8
    if style == "bin":
        return y1 + 12, x1 + w // 5, x2 - w // 5
    return y1 + 1, x1 + 4, x2 - 4


def paint_room(room: Room, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall and floor: float32 RGB [H, W, 3] and int32 labels [H, W]."""
    rng = np.random.default_rng(room.seed)
    rows = np.arange(height, dtype=np.float32)[:, None, None]
    cols = np.arange(width, dtype=np.float32)[None, :, None]
    wall = np.asarray(room.wall_rgb, np.float32) * (1.05 - 0.15 * rows / room.horizon)
    floor_shade = 0.8 + 0.25 * (rows - room.horizon) / (height - room.horizon)
    planks = 1.0 + 0.05 * np.sin(cols * rng.uniform(0.05, 0.2) + rows * 0.02)
    floor = np.asarray(room.floor_rgb, np.float32) * floor_shade * planks
    image = floor.astype(np.float32)
    image[: room.horizon] = wall[: room.horizon]
    image += rng.normal(0.0, 3.0, size=(height, width, 1)).astype(np.float32)
    labels = np.where(np.arange(height)[:, None] < room.horizon, WALL, FLOOR).astype(np.int32)
    labels = np.broadcast_to(labels, (height, width)).copy()
    return image, labels


def paint_thing(image: np.ndarray, labels: np.ndarray, thing: Thing, parts: list[Part]) -> None:
    """Paint the parts of one thing over what is there (in place), shading top-left to bottom-right."""
    x1, y1, x2, y2 = _parts_box(parts, image.shape[1], image.shape[0])
    if x2 <= x1 or y2 <= y1:
        return
    h, w = y2 - y1, x2 - x1
    rng = np.random.default_rng(thing.seed)
    base = np.asarray(thing.rgb, np.float32)
    ys = np.linspace(1.12, 0.9, h, dtype=np.float32)[:, None]
    xs = np.linspace(1.04, 0.96, w, dtype=np.float32)[None, :]
    light = ys * xs
    if thing.texture == 1:
        light = light + rng.normal(0.0, 0.05, size=(h, w)).astype(np.float32)
    elif thing.texture == 2:
        light = light * (1.0 + 0.08 * np.sign(np.sin(np.arange(w, dtype=np.float32) / rng.uniform(2.0, 5.0))))[None, :]
    for part in parts:
        mask = np.zeros((h, w), np.uint8)
        _fill(mask, part, -x1, -y1)
        on = mask.astype(bool)
        window = image[y1:y2, x1:x2]
        window[on] = np.clip(base * part[-1], 0, 255)[None, :] * light[on][:, None]
        labels[y1:y2, x1:x2][on] = thing.label


def paint_things(image: np.ndarray, labels: np.ndarray, things: list[Thing]) -> None:
    for thing in things:
        if thing.form in OBJECT_SHAPES:
            parts = object_parts(thing.form, thing.box)
        else:
            parts = furniture_parts(thing.form, thing.box, thing.is_open)
        paint_thing(image, labels, thing, parts)


def view_frame(
    canvas: tuple[np.ndarray, np.ndarray], crop_x: int, width: int, held: list[Thing]
) -> tuple[np.ndarray, np.ndarray]:
    """One frame of a canvas: the view from ``crop_x``, what the agent holds painted over it; RGB uint8, labels."""
    image, labels = (layer[:, crop_x : crop_x + width].copy() for layer in canvas)
    paint_things(image, labels, held)
    return np.clip(image, 0, 255).astype(np.uint8), labels


def _fill(mask: np.ndarray, part: Part, dx: int, dy: int) -> None:
    kind = part[0]
    if kind == "rect":
        _, x1, y1, x2, y2, _ = part
        mask[max(y1 + dy, 0) : max(y2 + dy, 0), max(x1 + dx, 0) : max(x2 + dx, 0)] = 1
    elif kind == "ellipse":
        _, cx, cy, ax, ay, _ = part
        cv2.ellipse(mask, (cx + dx, cy + dy), (max(ax, 1), max(ay, 1)), 0, 0, 360, 1, -1)
    else:
        points = np.asarray([(x + dx, y + dy) for x, y in part[1]], np.int32)
        cv2.fillPoly(mask, [points], 1)


def _parts_box(parts: list[Part], width: int, height: int) -> tuple[int, int, int, int]:
    xs, ys = [], []
    for part in parts:
        if part[0] == "rect":
            xs += [part[1], part[3]]
            ys += [part[2], part[4]]
        elif part[0] == "ellipse":
            xs += [part[1] - part[3] - 1, part[1] + part[3] + 2]
            ys += [part[2] - part[4] - 1, part[2] + part[4] + 2]
        else:
            xs += [x for x, _ in part[1]] + [max(x for x, _ in part[1]) + 1]
            ys += [y for _, y in part[1]] + [max(y for _, y in part[1]) + 1]
    return max(min(xs), 0), max(min(ys), 0), min(max(xs), width), min(max(ys), height)
