"""Masking the placed object: exact from replay instance masks, estimated from the put block's frames."""

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from alfredfc.alfred.replay import read_color_to_object_id, read_instance_mask
from alfredfc.errors import EpisodeError
from alfredfc.stages.mask import mask_placed_object
from alfredfc.stages.mask_estimate import estimate_mask
from alfredfc.stages.mask_fill import fill_region
from alfredfc.stages.mask_inputs import MaskInputs

SIZE = 300
MIN_CONFIDENCE = 0.75  # recipes/alfred-fc.toml mask.min_confidence
PLACED_ID = "Apple|+01.00|+00.90|-01.50"
PLACED_COLOR = (12, 200, 77)  # (r, g, b) key order = cv2.imread channel order
TABLE_COLOR = (90, 10, 240)


def _jpeg(image: np.ndarray) -> np.ndarray:
    """Round-trip through JPEG like ALFRED's raw_images, so the estimator sees compression noise."""
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    return cv2.imdecode(data, cv2.IMREAD_COLOR)


def _room(rng: np.random.Generator, wall: tuple[int, int, int]) -> np.ndarray:
    image = np.empty((SIZE, SIZE, 3), np.uint8)
    image[:] = wall
    cv2.rectangle(image, (0, 200), (SIZE, SIZE), (70, 60, 50), -1)  # floor
    noise = rng.integers(-6, 7, size=image.shape)
    return np.clip(image.astype(np.int16) + noise, 0, 255).astype(np.uint8)


def _draw_held(image: np.ndarray) -> np.ndarray:
    """The held object: large, lower middle, at the same screen place in every view."""
    cv2.ellipse(image, (150, 255), (55, 40), 0, 0, 360, (30, 180, 230), -1)
    return image


def _scene(seed: int = 0, placed_center=(200, 128)):
    """(MaskInputs without replay data, the true placed-object mask)."""
    rng = np.random.default_rng(seed)
    put_view = _room(rng, (200, 200, 190))
    table = np.zeros((SIZE, SIZE), np.uint8)
    cv2.rectangle(table, (60, 130), (270, 240), 1, -1)
    put_view[table.astype(bool)] = (150, 110, 60)
    put_first = _draw_held(put_view.copy())
    held = np.all(put_first == (30, 180, 230), axis=2)
    truth = np.zeros((SIZE, SIZE), np.uint8)
    if placed_center is not None:
        cv2.circle(truth, placed_center, 18, 1, -1)  # bottom part on the table, top part over the wall
    after = put_view.copy()
    after[truth.astype(bool)] = (40, 160, 40)

    pickup_view = _room(rng, (120, 140, 200))
    cv2.rectangle(pickup_view, (20, 150), (140, 230), (60, 60, 160), -1)  # counter of the pickup view
    pickup_first = pickup_view.copy()
    cv2.circle(pickup_first, (80, 140), 14, (40, 160, 40), -1)  # the target before the grasp
    pickup_held = _draw_held(pickup_view.copy())

    inputs = MaskInputs(
        after_place=_jpeg(after),
        put_block_first=_jpeg(put_first),
        receptacle_mask=table.astype(bool) & ~held,
        pickup_first=_jpeg(pickup_first),
        pickup_held=_jpeg(pickup_held),
        source="synthetic test scene",
    )
    return inputs, truth.astype(bool)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_replay_mask_is_exact_and_resized_nearest_from_600():
    inputs, truth = _scene()
    instance = np.zeros((600, 600, 3), np.uint8)
    instance[:] = TABLE_COLOR
    instance[np.kron(truth, np.ones((2, 2), bool)).astype(bool)] = PLACED_COLOR
    colors = {PLACED_COLOR: PLACED_ID, TABLE_COLOR: "DiningTable|+01.00|+00.00|-01.50"}
    masked = mask_placed_object(
        replace(inputs, instance_mask=instance, color_to_object_id=colors, placed_object_id=PLACED_ID)
    )
    assert masked.method == "replay" and masked.fill == "zeros"
    np.testing.assert_array_equal(masked.object_mask, truth)
    assert (masked.image[truth] == 0).all()
    np.testing.assert_array_equal(masked.image[~truth], inputs.after_place[~truth])


def test_replay_without_the_placed_id_is_mask_not_found():
    inputs, _ = _scene()
    instance = np.zeros((SIZE, SIZE, 3), np.uint8)
    with pytest.raises(EpisodeError) as error:
        mask_placed_object(
            replace(
                inputs, instance_mask=instance, color_to_object_id={TABLE_COLOR: "Table|1"}, placed_object_id=PLACED_ID
            )
        )
    assert error.value.reason == "mask_not_found" and PLACED_ID in error.value.message


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_estimate_matches_truth_with_pickup_frames(seed):
    inputs, truth = _scene(seed)
    masked = mask_placed_object(inputs)
    assert masked.method == "estimated"
    assert _iou(masked.object_mask, truth) >= 0.85
    assert masked.confidence >= MIN_CONFIDENCE  # whole, resting on the table, away from the held object


def test_a_relit_held_object_is_not_taken_for_the_placed_one():
    """Real held objects change shading between views (median channel change 27-48): only the region carries."""
    inputs, truth = _scene()
    relit = np.clip(inputs.put_block_first.astype(np.int16) * 1.35, 0, 255).astype(np.uint8)
    held = _draw_held(np.zeros_like(relit)).any(axis=2)
    put_first = inputs.put_block_first.copy()
    put_first[held] = relit[held]
    masked = mask_placed_object(replace(inputs, put_block_first=put_first))
    assert _iou(masked.object_mask, truth) >= 0.85 and masked.confidence >= MIN_CONFIDENCE


def test_a_split_mask_is_uncertain():
    """Two separate changed regions on the receptacle: the object was seen only in parts (the real knife)."""
    inputs, _ = _scene()
    after = inputs.after_place.copy()
    cv2.circle(after, (110, 200), 12, (40, 160, 40), -1)
    estimate = estimate_mask(replace(inputs, after_place=after))
    assert estimate.whole < 1.0 and estimate.confidence == estimate.whole


def test_estimate_separates_a_placed_object_that_touches_the_held_one():
    inputs, truth = _scene(placed_center=(150, 203))  # touches the held object on screen
    masked = mask_placed_object(inputs)
    assert _iou(masked.object_mask, truth) >= 0.75
    # a third of it is where the held object was, found there by colour only: not confident enough to keep
    assert masked.confidence < MIN_CONFIDENCE
    # without the pickup frames the two merge into one region that lies mostly off the receptacle: the placed
    # object is found only by colour behind it, so the confidence is nil
    assert estimate_mask(replace(inputs, pickup_first=None, pickup_held=None)).clear == 0.0


def test_estimate_without_pickup_frames_when_apart():
    inputs, truth = _scene()
    assert _iou(mask_placed_object(replace(inputs, pickup_first=None, pickup_held=None)).object_mask, truth) >= 0.8


def test_nothing_placed_is_mask_not_found():
    inputs, _ = _scene(placed_center=None)  # the held object leaves the view, nothing appears
    with pytest.raises(EpisodeError) as error:
        mask_placed_object(inputs)
    assert error.value.reason == "mask_not_found" and "synthetic test scene" in error.value.message


def test_fills_touch_only_the_mask():
    image = np.random.default_rng(3).integers(0, 256, size=(SIZE, SIZE, 3), dtype=np.uint8)
    mask = np.zeros((SIZE, SIZE), bool)
    mask[100:140, 50:90] = True
    for fill in ("zeros", "mean", "inpaint"):
        out = fill_region(image, mask, fill)
        np.testing.assert_array_equal(out[~mask], image[~mask])
        assert not np.array_equal(out[mask], image[mask])
    mean = fill_region(image, mask, "mean")
    np.testing.assert_allclose(mean[mask][0], image[~mask].mean(axis=0), atol=0.5)
    with pytest.raises(ValueError, match="fill"):
        fill_region(image, mask, "blur")


def test_read_color_to_object_id_and_instance_mask(tmp_path):
    path = tmp_path / "augmented_traj_data.json"
    table = {
        "(12, 200, 77)": {"objectID": PLACED_ID, "objectType": "Apple"},
        "(90, 10, 240)": {"objectID": "DiningTable|1", "objectType": "DiningTable"},
    }
    path.write_text(json.dumps({"scene": {"color_to_object_type": table}}))
    assert read_color_to_object_id(path) == {PLACED_COLOR: PLACED_ID, TABLE_COLOR: "DiningTable|1"}

    png = tmp_path / "000000007.png"
    pixels = np.zeros((600, 600, 3), np.uint8)
    pixels[10:20, 10:20] = PLACED_COLOR
    cv2.imwrite(str(png), pixels)  # as the replay script writes them: no channel swap
    assert tuple(read_instance_mask(png)[15, 15]) == PLACED_COLOR


@pytest.mark.parametrize("content", ["not json", '{"scene": {}}', '{"scene": {"color_to_object_type": {"red": {}}}}'])
def test_bad_replay_json_names_the_file(tmp_path, content):
    path = tmp_path / "augmented_traj_data.json"
    path.write_text(content)
    with pytest.raises(EpisodeError) as error:
        read_color_to_object_id(path)
    assert error.value.reason == "bad_replay" and str(path) in error.value.message


def test_missing_instance_mask_names_the_file(tmp_path):
    with pytest.raises(EpisodeError, match="000000001.png"):
        read_instance_mask(tmp_path / "000000001.png")


def test_synthetic_root_replay_and_estimate(tmp_path):
    """Through the real reader on a synthetic root in the ALFRED layout, with replay masks."""
    from alfredfc.alfred.walk import walk_episodes
    from alfredfc.stages.mask_inputs import load_mask_inputs
    from alfredfc.synth import generate_root

    generate_root(tmp_path, 6, seed=0, replay_masks=True)
    kept = []
    for scan in walk_episodes(tmp_path):
        assert scan.status == "ok", scan.message
        exact = mask_placed_object(load_mask_inputs(scan.pair), fill="mean")
        assert exact.method == "replay" and exact.object_mask.any()
        plain = load_mask_inputs(scan.pair, use_replay=False)
        assert plain.instance_mask is None
        try:
            estimate = mask_placed_object(plain)
        except EpisodeError as error:
            assert error.reason == "mask_not_found"
            continue
        assert estimate.method == "estimated"
        if estimate.confidence >= MIN_CONFIDENCE:
            kept.append(_iou(estimate.object_mask, exact.object_mask))
    # measured: 4 kept (IoU 0.48, 0.82, 0.88, 0.99, mean 0.79), 2 uncertain or not found; bench_mask: 0.806 over 40
    assert len(kept) >= 3 and np.mean(kept) >= 0.75


def test_a_non_square_instance_mask_is_a_clean_reject_naming_the_file(tmp_path):
    png = tmp_path / "000000007.png"
    cv2.imwrite(str(png), np.zeros((600, 800, 3), np.uint8))
    with pytest.raises(EpisodeError) as error:
        read_instance_mask(png)
    assert (
        error.value.reason == "bad_instance_mask" and str(png) in error.value.message and "800x600" in str(error.value)
    )
    cv2.imwrite(str(png), np.zeros((320, 320, 3), np.uint8))  # any square size: the real replay's is 320
    assert read_instance_mask(png).shape == (320, 320, 3)


def test_half_a_replay_is_missing_replay(tmp_path):
    from alfredfc.alfred.replay import read_replay

    assert read_replay(tmp_path) is None
    (tmp_path / "instance_masks").mkdir()
    with pytest.raises(EpisodeError) as error:
        read_replay(tmp_path)
    assert error.value.reason == "missing_replay" and "augmented_traj_data.json" in error.value.message


@pytest.mark.parametrize("policy", ["reject", "keep"])
def test_the_uncertain_rule_is_applied_once_to_the_recorded_confidence(tmp_path, monkeypatch, policy):
    """An estimate of confidence 0.74996 is recorded as 0.75: at mask.min_confidence 0.75 it is certain for the
    reject, for the flag and for validate alike (the reject once read the raw value, the flag the rounded one)."""
    from alfredfc.alfred.walk import walk_episodes
    from alfredfc.recipe.build import MaskConfig, RegionsConfig
    from alfredfc.stages import mask
    from alfredfc.stages.extract import extract_pair
    from alfredfc.stages.mask import is_uncertain
    from alfredfc.stages.mask_estimate import MaskEstimate
    from alfredfc.synth import generate_root

    generate_root(tmp_path, 1, seed=0)
    scan = next(iter(walk_episodes(tmp_path)))

    def boundary(inputs, score):
        return MaskEstimate(np.asarray(inputs.receptacle_mask), on_receptacle=score, whole=1.0, clear=1.0)

    config = MaskConfig(min_confidence=0.75, uncertain=policy)
    regions = RegionsConfig(source="fasterrcnn_resnet50_fpn")
    monkeypatch.setattr(mask, "estimate_mask", lambda inputs: boundary(inputs, 0.74996))
    pair = extract_pair(scan, config, regions, ["__background__"])
    assert pair.mask_confidence == 0.75 and not pair.mask_uncertain
    assert not is_uncertain(pair.mask_confidence, config.min_confidence)  # validate's check of the flag
    monkeypatch.setattr(mask, "estimate_mask", lambda inputs: boundary(inputs, 0.74994))
    if policy == "reject":
        with pytest.raises(EpisodeError, match="mask.min_confidence 0.75"):
            extract_pair(scan, config, regions, ["__background__"])
    else:
        pair = extract_pair(scan, config, regions, ["__background__"])
        assert pair.mask_confidence == 0.7499 and pair.mask_uncertain
