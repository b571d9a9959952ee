"""Typed records of ALFRED trajectories, as the rest of the toolkit sees them.

Box convention, everywhere in alfredfc: ``(x1, y1, x2, y2)`` in pixel coordinates of the 300x300 frame,
x = column, y = row, with ``x2``/``y2`` exclusive (a mask whose pixels span columns 10..19 has x1=10, x2=20).
That is torchvision's continuous convention, so areas are ``(x2 - x1) * (y2 - y1)`` and IoU needs no +1.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

FRAME_SIZE = 300  # raw_images are 300x300 in every ALFRED download
# the largest frame or mask side read (a replay's 600x600 masks fit); a header claiming more is refused before any
# pixel is decoded: 2048 x 2048 decodes to at most 32 MiB (4 channels of 16 bits), a 40000 x 30000 claim to 9 GiB
MAX_FRAME_SIDE = 2048

Box = tuple[float, float, float, float]


@dataclass(frozen=True)
class Annotation:
    repeat_idx: int
    task_desc: str
    high_descs: tuple[str, ...]
    votes: tuple[int, ...]


@dataclass(frozen=True)
class Interaction:
    """One PickupObject/PutObject/OpenObject/... low action and the frames it owns."""

    low_idx: int
    action: str
    object_id: str  # the objectId acted on (for PutObject: the placed object)
    object_type: str  # type of object_id by the objectId rule
    receptacle_id: str | None  # PutObject only
    receptacle_type: str | None
    mask_rle: tuple[tuple[int, int], ...]  # [[start, length], ...] over the flat 300x300 frame
    bbox: tuple[int, int, int, int]  # as in the JSON (y one row lower than the mask)
    point: tuple[int, int] | None  # (x=col, y=row)
    first_image: int  # index into Episode.image_names of the first frame of this action's block
    last_image: int  # index of the last frame of the block


@dataclass(frozen=True)
class Episode:
    episode_id: str  # "<split>/<task_dir>/<trial_dir>"
    alfred_split: str
    task_dir: str
    trial_dir: str
    task_id: str  # the JSON's own trial id: two folders holding one trial share it
    task_type: str
    scene: int  # scene_num
    traj_path: Path
    object_target: str
    parent_target: str
    mrecep_target: str  # the movable receptacle of pick_and_place_with_movable_recep ('' in the other task types)
    object_sliced: bool
    image_names: tuple[str, ...]  # as listed in the JSON ('%09d.png')
    image_low_indices: tuple[int, ...]  # the low action each listed image belongs to (its block)
    interactions: tuple[Interaction, ...]  # every interaction low action, in plan order
    annotations: tuple[Annotation, ...]

    @property
    def episode_dir(self) -> Path:
        return self.traj_path.parent


@dataclass(frozen=True)
class PickPlacePair:
    """One placement of an episode (alfred.pairs) and what the dataset takes from it."""

    episode: Episode
    placement: int  # 0, 1, ... in the order of the placed objects' first pickup (alfred.pairs)
    pickup: Interaction  # the object's first PickupObject: the target frame and box
    put: Interaction  # its last PutObject: the destination frame and box
    carry: Interaction  # the PickupObject before that put (heat/cool/clean: the second), whose block shows the
    # object held as it is carried to the destination: where the mask estimate reads the held region from
    target_image: str  # file name on disk of the before-grasp frame, e.g. '000000047.jpg'
    destination_image: str  # file name on disk of the after-place frame
    target_image_index: int  # index into episode.image_names
    destination_image_index: int
    target_box: Box  # from the decoded PickupObject mask
    destination_box: Box  # from the decoded PutObject mask
    object_type: str
    receptacle_type: str
