import numpy as np
import pytest

from alfredfc.alfred.rle import decode_rle, mask_box
from alfredfc.errors import EpisodeError


def loop_decode(runs, height=300, width=300):
    """Reference decoder: one pixel at a time over the flat row-major frame."""
    flat = [False] * (height * width)
    for start, length in runs:
        for index in range(start, start + length):
            flat[index] = True
    return np.array(flat).reshape(height, width)


def test_single_row_run():
    mask = decode_rle([[305, 3]])
    assert mask.shape == (300, 300) and mask.dtype == bool
    assert mask.sum() == 3 and mask[1, 5:8].all()


def test_run_wraps_onto_next_row():
    mask = decode_rle([[298, 5]])  # columns 298, 299 of row 0, then 0..2 of row 1
    assert mask[0, 298:].all() and mask[1, :3].all() and mask.sum() == 5
    assert mask_box(mask) == (0.0, 0.0, 300.0, 2.0)


def test_adjacent_runs_and_last_pixel():
    mask = decode_rle([[0, 2], [2, 2], [89999, 1]])
    assert mask[0, :4].all() and mask[299, 299] and mask.sum() == 5


def test_matches_loop_decoder_on_random_runs():
    rng = np.random.default_rng(0)
    for _ in range(20):
        cuts = np.sort(rng.choice(np.arange(1, 90000), size=40, replace=False))
        runs = [[int(a), int(b - a)] for a, b in zip(cuts[0::2], cuts[1::2])]
        assert np.array_equal(decode_rle(runs), loop_decode(runs))


def test_small_frame_size():
    assert np.array_equal(decode_rle([[3, 4]], height=2, width=5), loop_decode([[3, 4]], 2, 5))


def test_empty_runs_give_an_empty_mask_whose_box_is_an_error():
    mask = decode_rle([])
    assert not mask.any()
    with pytest.raises(EpisodeError) as error:
        mask_box(mask)
    assert error.value.reason == "bad_mask"


@pytest.mark.parametrize(
    "runs",
    [
        [[89999, 2]],  # runs past the last pixel
        [[90000, 1]],  # starts past the last pixel
        [[-1, 3]],  # negative start
        [[10, 0]],  # empty run
        [[10, -2]],  # negative length
        [[10, 5], [12, 3]],  # overlapping
        [[50, 5], [10, 3]],  # unsorted
        [[1, 2, 3]],  # not a pair
        [[1.5, 2]],  # not integers
        [[1, 2], [3]],  # ragged
        [["1", "2"]],  # strings
    ],
)
def test_malformed_or_out_of_range_runs_are_rejected(runs):
    with pytest.raises(EpisodeError) as error:
        decode_rle(runs)
    assert error.value.reason == "bad_mask"


def test_box_is_xyxy_with_exclusive_ends():
    mask = np.zeros((300, 300), dtype=bool)
    mask[20:31, 10:20] = True  # rows 20..30, columns 10..19
    assert mask_box(mask) == (10.0, 20.0, 20.0, 31.0)
    x1, y1, x2, y2 = mask_box(mask)
    assert (x2 - x1) * (y2 - y1) == mask.sum()
