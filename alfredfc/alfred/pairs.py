"""The pickup/put pair of an episode: which object is fetched, where it goes, and the two frames that show it.

Rule (checked on every real pick_and_place_simple trajectory, see ../shared/alfred/README.md): let T be
``object_target`` (+ 'Sliced' when ``object_sliced``). A pair is a PickupObject of an object of type T followed by
the first PutObject of that same objectId before any other pickup; the episode's pair is the LAST such pair (sliced
tasks first carry the knife, or a whole object, elsewhere). OpenObject/CloseObject around either action do not
matter. The before-grasp frame is the first image of the PickupObject's block; the after-place frame is the last
image of the PutObject's block (never the episode's final frame, which a CloseObject after the put may follow).
"""

from __future__ import annotations

from pathlib import Path

from alfredfc.alfred.frames import frame_file_name
from alfredfc.alfred.records import Episode, Interaction, PickPlacePair
from alfredfc.alfred.rle import decode_rle, mask_box
from alfredfc.errors import EpisodeError


def target_type(episode: Episode) -> str:
    return episode.object_target + ("Sliced" if episode.object_sliced else "")


def find_pair(episode: Episode, frames_dir: Path | None) -> PickPlacePair:
    """The episode's pair; frame names are resolved against ``frames_dir`` (None: the full download's .jpg names)."""
    wanted = [(pickup, put) for pickup, put in _pickup_puts(episode.interactions)
              if pickup.object_type == target_type(episode)]
    if not wanted:
        raise EpisodeError(
            "no_pickup_put_pair",
            f"{episode.traj_path}: no PickupObject of a {target_type(episode)} followed by a PutObject of it",
        )
    return _pair(episode, *wanted[-1], frames_dir)


def placement_pairs(episode: Episode, frames_dir: Path | None) -> list[PickPlacePair]:
    """Every placement of the plan (any object type), in plan order: what bench_mask scores."""
    return [_pair(episode, pickup, put, frames_dir) for pickup, put in _pickup_puts(episode.interactions)]


def _pair(episode: Episode, pickup: Interaction, put: Interaction, frames_dir: Path | None) -> PickPlacePair:
    target_index, destination_index = pickup.first_image, put.last_image
    return PickPlacePair(
        episode=episode,
        pickup=pickup,
        put=put,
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
