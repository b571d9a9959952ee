"""The extract stage's target frame on real AI2-THOR frames (../shared/alfred-real-pixels; the vendored sample holds
only the frames the masking reads):
the first frame of the object's FIRST PickupObject block, also in heat/clean episodes where the mask estimate reads
the frames of the second pickup (pair.carry)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from helpers import SHARED, needs_shared

from alfredfc.alfred.frames import frame_path, load_frame
from alfredfc.alfred.walk import walk_episodes
from alfredfc.paths import DEFAULT_RECIPE
from alfredfc.recipe import load_recipe
from alfredfc.recipe.build import BuildRecipe
from alfredfc.stages.extract import ExtractedPair, extract_or_reject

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
        if not isinstance(extracted, ExtractedPair):  # pick two's first placement: no replay colour for its bottle
            assert pair.carry.first_image == pair.pickup.first_image, extracted
            continue
        extracted_pairs += 1
        first_pickup = load_frame(frame_path(pair.episode, pair.pickup.first_image))
        assert pair.target_image == f"{pair.pickup.first_image:09d}.jpg"
        assert np.array_equal(extracted.target, first_pickup), (pair.episode.episode_dir, pair.placement)
    assert extracted_pairs >= 3
    for scan in carried_later:
        carry = load_frame(frame_path(scan.pair.episode, scan.pair.carry.first_image))
        assert not np.array_equal(carry, load_frame(frame_path(scan.pair.episode, scan.pair.pickup.first_image)))
