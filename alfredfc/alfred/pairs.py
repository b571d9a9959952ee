"""The placements of an episode: which objects are fetched, where they go, and the two frames that show each.

Rule (checked on all 6,286 real trajectories of the six placement task types, see ../shared/alfred/README.md): let T
be the carried type: ``object_target`` (+ 'Sliced' when ``object_sliced``), or in a movable-receptacle episode
``mrecep_target``. Every objectId of type T that is picked up and later put (while held: no other pickup between)
is one placement, numbered 0, 1, ... in the order of its first pickup. Its before-grasp frame is the first image of
that object's FIRST PickupObject block (the object where it lay: heat/cool/clean episodes pick it up again after
the Microwave/Fridge/SinkBasin), its after-place frame the last image of its LAST PutObject block (after the final
placement; never the episode's final frame, which a CloseObject after the put may follow); the boxes come from
those two actions' masks. A pick_and_place_simple episode has at most one placement, and it is the pair of the rule
the paper's build always used (its target is picked up and put once; sliced tasks first carry the knife
elsewhere). pick_two_obj_and_place episodes have two, the others one: 7,408 on the real files. A
movable-receptacle episode's goal names the final receptacle ("Place a glass with a fork in it on the table"), so
its pair is the movable receptacle (the Cup, with the Fork in it or not yet) taken to ``parent_target``: in all
1,055 real episodes of the type the last put onto ``parent_target`` is the movable receptacle's, and every one
picks it up, so every one gives a pair. Episodes without any are 'no_pickup_put_pair' (sliced targets cut where they
lie: no slice is carried).
"""

from __future__ import annotations

from pathlib import Path

from alfredfc.alfred.frames import frame_file_name
from alfredfc.alfred.records import Episode, Interaction, PickPlacePair
from alfredfc.alfred.rle import decode_rle, mask_box
from alfredfc.errors import EpisodeError

MOVABLE_RECEPTACLE_TASK = "pick_and_place_with_movable_recep"
PICK_TWO_TASK = "pick_two_obj_and_place"  # "two X": both objects of the target type are its referents
# ALFRED's task types whose episodes fetch an object and place it on a receptacle: the ones this rule reads
PLACEMENT_TASK_TYPES = (
    "pick_and_place_simple",
    PICK_TWO_TASK,
    MOVABLE_RECEPTACLE_TASK,
    "pick_heat_then_place_in_recep",
    "pick_cool_then_place_in_recep",
    "pick_clean_then_place_in_recep",
)


def target_type(episode: Episode) -> str:
    """The carried object's type: the movable receptacle in its task type, else the (sliced) target."""
    if episode.task_type == MOVABLE_RECEPTACLE_TASK:
        return episode.mrecep_target
    return episode.object_target + ("Sliced" if episode.object_sliced else "")


def find_placements(episode: Episode, frames_dir: Path | None) -> tuple[PickPlacePair, ...]:
    """The episode's placements in order of first pickup (at least one, else EpisodeError with the reason); frame
    names are resolved against ``frames_dir`` (None: the full download's .jpg names)."""
    target = target_type(episode)
    first_pickup: dict[str, Interaction] = {}  # objectId -> its first PickupObject, in pickup order
    last_put: dict[str, Interaction] = {}
    carry: dict[str, Interaction] = {}  # objectId -> the PickupObject before its last put
    held = None  # the PickupObject of the object in the agent's hand: a put counts only for the object held
    for interaction in episode.interactions:
        if interaction.action == "PickupObject":
            held = interaction
            if interaction.object_type == target:
                first_pickup.setdefault(interaction.object_id, interaction)
        elif interaction.action == "PutObject" and held is not None and interaction.object_id == held.object_id:
            if interaction.object_id in first_pickup:
                last_put[interaction.object_id], carry[interaction.object_id] = interaction, held
            held = None
    placed = [
        (pickup, last_put[object_id], carry[object_id])
        for object_id, pickup in first_pickup.items()
        if object_id in last_put
    ]
    if placed:
        return tuple(
            _pair(episode, pickup, put, frames_dir, placement, held)
            for placement, (pickup, put, held) in enumerate(placed)
        )
    raise EpisodeError(
        "no_pickup_put_pair",
        f"{episode.traj_path}: no PickupObject of a {target} followed by a PutObject of it",
    )


def placement_pairs(episode: Episode, frames_dir: Path | None) -> list[PickPlacePair]:
    """Every placement of the plan (any object type), in plan order: what bench_mask scores."""
    return [
        _pair(episode, pickup, put, frames_dir, index, pickup)
        for index, (pickup, put) in enumerate(_pickup_puts(episode.interactions))
    ]


def _pair(
    episode: Episode, pickup: Interaction, put: Interaction, frames_dir: Path | None, placement: int, carry: Interaction
) -> PickPlacePair:
    target_index, destination_index = pickup.first_image, put.last_image
    return PickPlacePair(
        episode=episode,
        placement=placement,
        pickup=pickup,
        put=put,
        carry=carry,
        target_image=frame_file_name(episode.image_names[target_index], frames_dir),
        destination_image=frame_file_name(episode.image_names[destination_index], frames_dir),
        target_image_index=target_index,
        destination_image_index=destination_index,
        target_box=_box(pickup, episode),
        destination_box=_box(put, episode),
        object_type=pickup.object_type,
        receptacle_type=put.receptacle_type,
    )


def _pickup_puts(interactions: tuple[Interaction, ...]) -> list[tuple[Interaction, Interaction]]:
    """Each PickupObject with the first PutObject of the same objectId before the next pickup."""
    held = None  # the PickupObject whose put is still to come
    pairs = []
    for interaction in interactions:
        if interaction.action == "PickupObject":
            held = interaction
        elif interaction.action == "PutObject" and held is not None and interaction.object_id == held.object_id:
            pairs.append((held, interaction))
            held = None
    return pairs


def _box(interaction: Interaction, episode: Episode):
    try:
        return mask_box(decode_rle(interaction.mask_rle))
    except EpisodeError as error:
        where = f"plan.low_actions[{interaction.low_idx}] ({interaction.action})"
        raise EpisodeError("bad_mask", f"{episode.traj_path}: {where}: {error.message}") from None
