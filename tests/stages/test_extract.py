"""The extract stage's target frame on real AI2-THOR frames (../shared/alfred-real-pixels; the vendored sample holds
only the frames the masking reads):
the first frame of the object's FIRST PickupObject block, also in heat/clean episodes where the mask estimate reads
the frames of the second pickup (pair.carry)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from helpers import SHARED, needs_shared

from alfredfc.alfred.frames import frame_path, load_frame
from alfredfc.alfred.rle import mask_box
from alfredfc.alfred.walk import walk_episodes
from alfredfc.boxes import box_iou
from alfredfc.paths import DEFAULT_RECIPE
from alfredfc.recipe import load_recipe
from alfredfc.recipe.build import BuildRecipe
from alfredfc.stages.extract import DESTINATION_BOX_MIN_IOU, ExtractedPair, destination_truth, extract_or_reject
from alfredfc.stages.mask import after_place_receptacle
from alfredfc.stages.mask_inputs import load_mask_inputs
from alfredfc.synth import generate_root

REAL = SHARED / "alfred-real-pixels" / "full_2.1.0"
TYPES = ("pick_heat_then_place_in_recep", "pick_clean_then_place_in_recep", "pick_two_obj_and_place")


@needs_shared("alfred-real-pixels/full_2.1.0")
def test_the_target_frame_is_the_first_pickup_even_when_the_carry_is_another():
    recipe = load_recipe(DEFAULT_RECIPE, BuildRecipe)
    scans = [scan for scan in walk_episodes(REAL, task_types=TYPES) if scan.pair is not None]
    carried_later = [scan for scan in scans if scan.pair.carry.first_image != scan.pair.pickup.first_image]
    assert len(carried_later) == 2  # the heat and the clean trial: picked up twice
    recipe_mask = replace(recipe.mask, uncertain="keep")
    extracted_pairs = 0
    for scan in scans:
        pair = scan.pair
        extracted = extract_or_reject(scan, recipe_mask, recipe.regions, ["__background__"])
        assert isinstance(extracted, ExtractedPair), extracted  # pick two's first placement too (issue 32)
        extracted_pairs += 1
        first_pickup = load_frame(frame_path(pair.episode, pair.pickup.first_image))
        assert pair.target_image == f"{pair.pickup.first_image:09d}.jpg"
        assert np.array_equal(extracted.target, first_pickup), (pair.episode.episode_dir, pair.placement)
    assert extracted_pairs == 4
    for scan in carried_later:
        carry = load_frame(frame_path(scan.pair.episode, scan.pair.carry.first_image))
        assert not np.array_equal(carry, load_frame(frame_path(scan.pair.episode, scan.pair.pickup.first_image)))


def _destination_boxes(scans):
    """(PutObject mask box, after-place receptacle box or None, the box the build takes) per pair."""
    rows = []
    for scan in scans:
        inputs = load_mask_inputs(scan.pair)
        pixels = after_place_receptacle(inputs)
        rows.append(
            (
                scan.pair.destination_box,
                None if pixels is None else mask_box(pixels),
                destination_truth(scan.pair, inputs),
            )
        )
    return rows


def _iou(a, b) -> float:
    return float(box_iou(np.asarray([a]), np.asarray([b]))[0, 0])


@needs_shared("alfred-real-pixels/full_2.1.0")
def test_real_destination_boxes_agree_with_the_after_place_frame():
    """On the real replays the PutObject mask's box (the frame before the put) is the receptacle's in the frame
    after it to IoU >= 0.98 (measured 0.981-1.000): the build keeps it."""
    rows = _destination_boxes(s for s in walk_episodes(REAL, task_types=TYPES) if s.pair is not None)
    assert len(rows) == 4 and all(after is not None for _, after, _ in rows)
    assert all(_iou(put, after) >= 0.98 and taken == put for put, after, taken in rows)


def test_a_destination_box_the_held_object_cut_is_replaced_by_the_after_place_box(tmp_path):
    """Synthetic replays (seed 0): where the held object hid the receptacle's edge from the PutObject mask, the box
    IoU with the after-place frame's receptacle falls below the threshold, and the after-place box is taken."""
    generate_root(tmp_path / "alfred", 40, 0, replay_masks=True)
    rows = _destination_boxes(s for s in walk_episodes(tmp_path / "alfred") if s.pair is not None)
    cut = [(put, after, taken) for put, after, taken in rows if _iou(put, after) < DESTINATION_BOX_MIN_IOU]
    assert cut and all(taken == after for _, after, taken in cut)
    assert all(taken == put for put, after, taken in rows if _iou(put, after) >= DESTINATION_BOX_MIN_IOU)
