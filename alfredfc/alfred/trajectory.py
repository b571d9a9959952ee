"""Parse one ALFRED ``traj_data.json`` into an Episode, with a reason code for every way it can be unusable.

Reasons: 'unreadable' (the file cannot be read), 'bad_json' (not JSON or not an object), 'no_plan' (no plan or
no images: ALFRED's test files), 'missing_key' / 'bad_value' (a field the toolkit reads is absent or of the wrong
type, or an integer outside the range its meaning allows: an image's low_idx outside the plan, a scene number,
a bbox or point outside the 300x300 frame, a vote below 0), 'bad_text' (a string that is not text: a lone UTF-16
surrogate such as JSON's "\\ud83d" cannot be written as UTF-8), 'bad_mask' (an interaction mask that is not a list
of [start, length] runs of integers inside the 300x300 frame: start 0..89999, length 1..90000 - start),
'no_annotations' (no turk annotation), 'empty_instruction' (a task_desc without a letter or digit once
NFKC-normalised: empty, whitespace, or only invisible characters such as zero-width spaces, word joiners, a BOM).
Every integer is range-checked where it is read (Python's JSON integers have no size limit: a run of length 2**63
would overflow the decoder's arithmetic). Messages name the file and the JSON path of the problem.
"""

from __future__ import annotations

import json
import re
import unicodedata
from pathlib import Path

from alfredfc.alfred.files import read_input
from alfredfc.alfred.records import FRAME_SIZE, Annotation, Episode, Interaction
from alfredfc.errors import EpisodeError

_INSTANCE_SUFFIX = re.compile(r"_\d+$")
FRAME_PIXELS = FRAME_SIZE * FRAME_SIZE  # RLE runs index the flattened 300x300 frame
INT32_MAX = 2**31 - 1  # the largest scene number or vote count read (they go into int32-sized fields)


def object_type(object_id: str) -> str:
    """Type of an AI2-THOR objectId: 'Apple|x|y|z' -> 'Apple', 'Apple|x|y|z|AppleSliced_1' -> 'AppleSliced'."""
    parts = object_id.split("|")
    if len(parts) == 5:
        return _INSTANCE_SUFFIX.sub("", parts[4])
    return parts[0]


def read_episode(traj_path: Path, alfred_split: str, task_dir: str, trial_dir: str) -> Episode:
    raw = read_input(traj_path, "missing_json", "unreadable")
    return parse_episode(raw, Path(traj_path), alfred_split, task_dir, trial_dir)


def parse_episode(raw: bytes, traj_path: Path, alfred_split: str, task_dir: str, trial_dir: str) -> Episode:
    """The Episode in ``raw`` (the bytes of ``traj_path``, passed in so a caller can also hash them)."""
    try:
        data = json.loads(raw)
    except (ValueError, RecursionError) as error:
        raise EpisodeError("bad_json", f"{traj_path}: not valid JSON ({error})") from None
    if not isinstance(data, dict):
        raise EpisodeError("bad_json", f"{traj_path}: the top level is {type(data).__name__}, not an object")
    if "plan" not in data or "images" not in data:
        raise EpisodeError("no_plan", f"{traj_path}: no plan/images (ALFRED's test files have none)")
    read = _Reader(traj_path)
    images = read.field(data, "images", list)
    low_actions = read.field(read.field(data, "plan", dict, "plan"), "low_actions", list, "plan.low_actions")
    if not images or not low_actions:
        raise EpisodeError("no_plan", f"{traj_path}: the plan has {len(low_actions)} low actions, {len(images)} images")
    image_names = tuple(
        _file_name(read.field(image, "image_name", str, f"images[{k}]"), f"images[{k}]", read)
        for k, image in enumerate(images)
    )
    image_low_indices = tuple(
        read.integer(
            image, "low_idx", 0, len(low_actions) - 1, f"images[{k}]", f"the plan's {len(low_actions)} low actions"
        )
        for k, image in enumerate(images)
    )
    blocks = _image_blocks(list(image_low_indices), read)
    pddl = read.field(data, "pddl_params", dict)
    scene = read.field(data, "scene", dict)
    return Episode(
        episode_id=f"{alfred_split}/{task_dir}/{trial_dir}",
        alfred_split=alfred_split,
        task_dir=task_dir,
        trial_dir=trial_dir,
        task_id=read.field(data, "task_id", str),
        task_type=read.field(data, "task_type", str),
        scene=read.integer(scene, "scene_num", 0, INT32_MAX, "scene"),
        traj_path=traj_path,
        object_target=read.field(pddl, "object_target", str, "pddl_params"),
        parent_target=read.field(pddl, "parent_target", str, "pddl_params"),
        mrecep_target=read.field(pddl, "mrecep_target", str, "pddl_params"),
        object_sliced=read.field(pddl, "object_sliced", bool, "pddl_params"),
        image_names=image_names,
        image_low_indices=image_low_indices,
        interactions=tuple(
            _interaction(index, action, blocks, read)
            for index, action in enumerate(low_actions)
            if "objectId" in read.field(action, "api_action", dict, f"plan.low_actions[{index}]")
        ),
        annotations=_annotations(data, read),
    )


class _Reader:
    """Typed field access whose errors name the file and the JSON path."""

    def __init__(self, traj_path: Path):
        self.traj_path = traj_path

    def field(self, obj, key: str, kind: type, where: str = ""):
        path = f"{where}.{key}" if where else key
        if not isinstance(obj, dict):
            raise EpisodeError("bad_value", f"{self.traj_path}: {where or 'the top level'} is not an object")
        if key not in obj:
            raise EpisodeError("missing_key", f"{self.traj_path}: {path} is missing")
        value = obj[key]
        # bool is a subclass of int: a JSON true where a number belongs is a bad value, not 1.
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise EpisodeError("bad_value", f"{self.traj_path}: {path} is {value!r:.60}, not {kind.__name__}")
        if kind is str:
            self.text(value, path)
        return value

    def text(self, value: str, where: str) -> None:
        """Strings go into UTF-8 files: one holding a lone surrogate (JSON "\\ud83d") would fail the write."""
        try:
            value.encode("utf-8")
        except UnicodeEncodeError as error:
            raise EpisodeError(
                "bad_text",
                f"{self.traj_path}: {where} holds a lone UTF-16 surrogate "
                f"({value[error.start]!r} at character {error.start}), not text",
            ) from None

    def integer(self, obj, key: str, low: int, high: int, where: str = "", meaning: str = "") -> int:
        """An integer field within ``low..high`` (inclusive): 'bad_value' naming the key and the range."""
        value = self.field(obj, key, int, where)
        if not low <= value <= high:
            path = f"{where}.{key}" if where else key
            raise EpisodeError(
                "bad_value",
                f"{self.traj_path}: {path} is {_short(value)}, outside {low}..{high}"
                + (f" ({meaning})" if meaning else ""),
            )
        return value

    def ints(self, obj, key: str, count: int, high: int, where: str) -> tuple[int, ...]:
        """``count`` integers, each within 0..``high``."""
        values = self.field(obj, key, list, where)
        if len(values) != count or not all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            raise EpisodeError("bad_value", f"{self.traj_path}: {where}.{key} is {values!r:.60}, not {count} integers")
        for k, value in enumerate(values):
            if not 0 <= value <= high:
                raise EpisodeError(
                    "bad_value",
                    f"{self.traj_path}: {where}.{key}[{k}] is {_short(value)}, outside 0..{high} (the 300x300 frame)",
                )
        return tuple(values)

    def runs(self, obj, key: str, where: str) -> tuple[tuple[int, int], ...]:
        """An RLE mask: [start, length] integer runs inside the flattened frame ('bad_mask' naming the run)."""
        mask = self.field(obj, key, list, where)
        for k, run in enumerate(mask):
            if not (
                isinstance(run, list)
                and len(run) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) for v in run)
            ):
                raise EpisodeError(
                    "bad_mask",
                    f"{self.traj_path}: {where}.{key}[{k}] is {run!r:.60}, not a [start, length] run of integers",
                )
            start, length = run
            if not (0 <= start < FRAME_PIXELS and 1 <= length <= FRAME_PIXELS - start):
                raise EpisodeError(
                    "bad_mask",
                    f"{self.traj_path}: {where}.{key}[{k}] is [{_short(start)}, "
                    f"{_short(length)}], outside the {FRAME_SIZE}x{FRAME_SIZE} frame "
                    f"(start 0..{FRAME_PIXELS - 1}, length 1..{FRAME_PIXELS} - start)",
                )
        return tuple((start, length) for start, length in mask)


def _short(value: int) -> str:
    """An integer for a message: a 4000-digit one is cut, not printed whole."""
    text = str(value)
    return text if len(text) <= 24 else f"{text[:12]}...({len(text.lstrip('-'))} digits)"


def _file_name(name: str, where: str, read: _Reader) -> str:
    """A frame is looked up in raw_images/ by this name: it must be one plain file name."""
    if not name.strip(".") or "/" in name or "\\" in name or "\x00" in name:
        raise EpisodeError("bad_value", f"{read.traj_path}: {where}.image_name {name!r:.60} is not a file name")
    return name


def _image_blocks(low_indices: list[int], read: _Reader) -> dict[int, tuple[int, int]]:
    """low_idx -> (first, last) image index. Images must be in plan order (low_idx never decreasing), so each low
    action's frames form one block whose first frame precedes the action; an image of no low action would take
    frames from the block they belong to."""
    blocks: dict[int, tuple[int, int]] = {}
    for image_index, low_idx in enumerate(low_indices):
        if image_index and low_idx < low_indices[image_index - 1]:
            raise EpisodeError("bad_value", f"{read.traj_path}: images[{image_index}] is out of plan order (low_idx)")
        blocks[low_idx] = (blocks.get(low_idx, (image_index,))[0], image_index)
    return blocks


def _interaction(index: int, action: dict, blocks: dict[int, tuple[int, int]], read: _Reader) -> Interaction:
    where = f"plan.low_actions[{index}]"
    api = read.field(action, "api_action", dict, where)
    args = read.field(read.field(action, "discrete_action", dict, where), "args", dict, f"{where}.discrete_action")
    args_where = f"{where}.discrete_action.args"
    mask = read.runs(args, "mask", args_where)
    if index not in blocks:
        raise EpisodeError("bad_value", f"{read.traj_path}: low action {index} owns no image")
    object_id = read.field(api, "objectId", str, f"{where}.api_action")
    action_name = read.field(api, "action", str, f"{where}.api_action")
    receptacle_id = None
    if action_name == "PutObject":
        receptacle_id = read.field(api, "receptacleObjectId", str, f"{where}.api_action")
    return Interaction(
        low_idx=index,
        action=action_name,
        object_id=object_id,
        object_type=object_type(object_id),
        receptacle_id=receptacle_id,
        receptacle_type=object_type(receptacle_id) if receptacle_id is not None else None,
        mask_rle=mask,
        bbox=read.ints(args, "bbox", 4, FRAME_SIZE, args_where),  # exclusive corners reach 300
        point=read.ints(args, "point", 2, FRAME_SIZE - 1, args_where),
        first_image=blocks[index][0],
        last_image=blocks[index][1],
    )


def _annotations(data: dict, read: _Reader) -> tuple[Annotation, ...]:
    anns = read.field(read.field(data, "turk_annotations", dict), "anns", list, "turk_annotations")
    if not anns:
        raise EpisodeError("no_annotations", f"{read.traj_path}: turk_annotations.anns is empty")
    annotations = []
    for repeat_idx, ann in enumerate(anns):
        where = f"turk_annotations.anns[{repeat_idx}]"
        high_descs = read.field(ann, "high_descs", list, where)
        votes = read.field(ann, "votes", list, where)
        if not all(isinstance(text, str) for text in high_descs):
            raise EpisodeError("bad_value", f"{read.traj_path}: {where}.high_descs holds a non-string")
        for k, text in enumerate(high_descs):
            read.text(text, f"{where}.high_descs[{k}]")
        if not all(isinstance(vote, int) and not isinstance(vote, bool) for vote in votes):
            raise EpisodeError("bad_value", f"{read.traj_path}: {where}.votes holds a non-integer")
        if not all(0 <= vote <= INT32_MAX for vote in votes):
            raise EpisodeError("bad_value", f"{read.traj_path}: {where}.votes holds a count outside 0..{INT32_MAX}")
        task_desc = read.field(ann, "task_desc", str, where)
        if not any(c.isalnum() for c in unicodedata.normalize("NFKC", task_desc)):
            raise EpisodeError(
                "empty_instruction",
                f"{read.traj_path}: {where}.task_desc is {task_desc!r:.40}: no "
                "letter or digit once NFKC-normalised, no instruction",
            )
        annotations.append(Annotation(repeat_idx, task_desc, tuple(high_descs), tuple(votes)))
    return tuple(annotations)
