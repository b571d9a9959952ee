"""Pick two ("two X"): the target type's other object is a true referent, never a clear miss of the target, and the
second placement's after-place frame hides the first object too (replay masks), on the real pick-two trial of
../shared/alfred-real-pixels (its replay shows one bottle only by a class colour: ids are not the trajectory's)."""

from __future__ import annotations

import numpy as np
from helpers import SHARED, needs_shared

from alfredfc.alfred.replay import read_instance_mask, read_replay
from alfredfc.alfred.walk import walk_episodes
from alfredfc.boxes import box_iou
from alfredfc.recipe.build import SampleConfig
from alfredfc.stages.label import other_referent
from alfredfc.stages.mask import mask_placed_object
from alfredfc.stages.mask_inputs import load_mask_inputs
from alfredfc.stages.oracle import ReplayFiles, instance_ids, referent_boxes, visible_objects
from alfredfc.stages.samples import PairCandidates, make_samples

REAL = SHARED / "alfred-real-pixels" / "full_2.1.0"


def _placements():
    scans = list(walk_episodes(REAL, task_types=("pick_two_obj_and_place",)))
    assert [s.placement for s in scans] == [0, 1]
    return [s.pair for s in scans]


def _candidates(pair, regions: np.ndarray, destination: np.ndarray, referents) -> PairCandidates:
    n = len(regions)
    return PairCandidates(
        pair_index=0,
        episode=pair.episode.episode_id,
        alfred_split="train",
        scene=pair.episode.scene,
        object_type=pair.object_type,
        receptacle_type=pair.receptacle_type,
        instructions=tuple((a.repeat_idx, a.task_desc) for a in pair.episode.annotations),
        target_rows=np.arange(n),
        target_ious=box_iou(regions, np.asarray([pair.target_box]))[:, 0],
        destination_rows=np.arange(n, n + len(destination)),
        destination_ious=box_iou(destination, np.asarray([pair.destination_box]))[:, 0],
        target_referent=None if referents is None else other_referent(regions, referents, 0.3),
    )


@needs_shared("alfred-real-pixels/full_2.1.0")
def test_the_other_spray_bottle_is_never_a_clear_miss_of_the_target():
    first, second = _placements()
    replay = read_replay(first.episode.episode_dir)
    referents = referent_boxes(first, replay, min_area=16)
    # found without the replay's ids: the one other bottle, where the trajectory's own mask of its pickup shows it
    assert len(referents) == 1 and box_iou(np.asarray(referents), np.asarray([second.target_box]))[0, 0] > 0.9
    assert referent_boxes(second, replay, min_area=16) == []  # the first bottle is out of that view
    # regions of the target frame: every replay object (the oracle's; the two bottles share one class colour), and
    # each bottle alone as a detector finds it (boxes of the trajectory's pickup masks)
    target = ReplayFiles(read_instance_mask(replay.before(first.pickup.low_idx)), replay.color_to_object_id)
    oracle_regions, _ = visible_objects(target, None, 16, ["__background__"])
    other = len(oracle_regions) + 1
    regions = np.concatenate([oracle_regions, np.asarray([first.target_box, second.target_box], np.float32)])
    destination = np.asarray([first.destination_box, [0, 0, 60, 60]], np.float32)
    config = SampleConfig(negative_kinds={"region": 1.0}, balance_ratio=50.0)  # negatives use every clear miss

    def target_misses(referent):
        pair = _candidates(first, regions, destination, referent)
        assert pair.target_ious[other] <= config.negative_iou  # a clear miss by its IoU with the target box
        samples = make_samples([pair], "train", 400, config, np.random.default_rng(0))
        return {s.target_region for s in samples if s.y_targ == 0}

    assert other in target_misses(None)  # without the rule the other bottle is a clear-miss candidate
    misses = target_misses(referents)
    assert misses and other not in misses


@needs_shared("alfred-real-pixels/full_2.1.0")
def test_the_second_placement_hides_the_first_bottle_on_the_counter_too():
    second = _placements()[1]
    replay = read_replay(second.episode.episode_dir)
    after = ReplayFiles(read_instance_mask(replay.after(second.put.low_idx)), replay.color_to_object_id)
    ids = instance_ids(after)
    names = [after.color_to_object_id[c] for c in sorted(after.color_to_object_id)]
    bottles = {names[i]: ids == i for i in np.unique(ids[ids >= 0]) if names[i].startswith("SprayBottle")}
    assert set(bottles) == {"SprayBottle|class84", second.put.object_id}  # the first one only by a class colour
    masked = mask_placed_object(load_mask_inputs(second))
    for pixels in bottles.values():
        assert pixels.sum() > 1000 and masked.object_mask[pixels].all() and not masked.image[pixels].any()


@needs_shared("alfred-real-pixels/full_2.1.0")
def test_the_first_placement_masks_its_bottle_though_the_replay_keys_its_colour_to_the_second_id():
    """The replay's one colour table keys the placed bottle's colour to the second bottle's id (both puts' after-place
    frames give their placed bottle that colour), so by the trajectory's id the first bottle has no colour: the
    replay mask takes the pair's type, and the first placement builds."""
    first, second = _placements()
    replay = read_replay(first.episode.episode_dir)
    assert first.put.object_id not in replay.color_to_object_id.values()
    after = ReplayFiles(read_instance_mask(replay.after(first.put.low_idx)), replay.color_to_object_id)
    ids = instance_ids(after)
    names = [after.color_to_object_id[c] for c in sorted(after.color_to_object_id)]
    shown = {names[i]: ids == i for i in np.unique(ids[ids >= 0]) if names[i].startswith("SprayBottle")}
    assert set(shown) == {second.put.object_id}  # the first bottle, on the counter, by the colour keyed to the second
    masked = mask_placed_object(load_mask_inputs(first))
    assert masked.method == "replay" and masked.object_mask[shown[second.put.object_id]].all()
    assert 1000 < masked.object_mask.sum() < 1400 and not masked.image[masked.object_mask].any()
