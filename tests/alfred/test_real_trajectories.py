"""The reader on real files (the vendored nine everywhere; all of ../shared/alfred where it exists) against a second
extraction written with plain loops over the raw JSON."""

import json

import pytest
from helpers import (
    SHARED,
    VENDORED_JSON,
    shared_marks,
)

from alfredfc.alfred.rle import decode_rle
from alfredfc.alfred.summary import scan_record
from alfredfc.alfred.walk import walk_episodes

REAL_ROOT = SHARED / "alfred" / "json_2.1.0"
# real files on every machine: 6 pick_and_place_simple trajectories, one per rule case (tests/fixtures/alfred-json)
VENDORED_ROOT = VENDORED_JSON
# (root, pick_and_place_simple trajectories, of which without a pair)
REAL_ROOTS = [
    pytest.param(VENDORED_ROOT, 6, 1, id="vendored"),
    pytest.param(REAL_ROOT, 1034 + 46 + 30, 22, id="shared", marks=shared_marks("alfred/json_2.1.0")),
]


# --- the real files ------------------------------------------------------------------------------------------------


def independent_extraction(traj_path):
    """Pair, frames and boxes from the raw JSON with plain loops and run geometry (no decoded pixels)."""
    data = json.loads(traj_path.read_text())
    pddl = data["pddl_params"]
    wanted = pddl["object_target"] + ("Sliced" if pddl["object_sliced"] else "")

    def type_of(object_id):
        parts = object_id.split("|")
        if len(parts) == 5:
            name = parts[4]
            while name and name[-1].isdigit():
                name = name[:-1]
            return name[:-1] if name.endswith("_") else name
        return parts[0]

    def run_box(runs):
        x1 = y1 = 10**9
        x2 = y2 = -1
        for start, length in runs:
            end = start + length - 1
            first_row, last_row = start // 300, end // 300
            if first_row == last_row:
                cols = (start % 300, end % 300)
            else:
                cols = (0, 299)
            x1, x2 = min(x1, cols[0]), max(x2, cols[1])
            y1, y2 = min(y1, first_row), max(y2, last_row)
        return [float(x1), float(y1), float(x2 + 1), float(y2 + 1)]

    found, holding = None, None
    for low_idx, action in enumerate(data["plan"]["low_actions"]):
        api = action["api_action"]
        if api["action"] == "PickupObject":
            holding = (low_idx, action) if type_of(api["objectId"]) == wanted else None
        elif api["action"] == "PutObject" and holding and holding[1]["api_action"]["objectId"] == api["objectId"]:
            found, holding = (holding, (low_idx, action)), None
    if found is None:
        return None
    (pick_low, pick), (put_low, put) = found
    first = min(k for k, image in enumerate(data["images"]) if image["low_idx"] == pick_low)
    last = max(k for k, image in enumerate(data["images"]) if image["low_idx"] == put_low)
    return {
        "scene": data["scene"]["scene_num"],
        "object_type": type_of(pick["api_action"]["objectId"]),
        "receptacle_type": type_of(put["api_action"]["receptacleObjectId"]),
        "target_image": "%09d.jpg" % first,
        "destination_image": "%09d.jpg" % last,
        "target_box": run_box(pick["discrete_action"]["args"]["mask"]),
        "destination_box": run_box(put["discrete_action"]["args"]["mask"]),
        "n_instructions": len(data["turk_annotations"]["anns"]),
        "parent_target": pddl["parent_target"],
        "sliced": pddl["object_sliced"],
    }


@pytest.mark.slow
@pytest.mark.parametrize(("root", "trajectories", "without_pair"), REAL_ROOTS)
def test_real_episodes_match_an_independent_extraction(root, trajectories, without_pair):
    scans = list(walk_episodes(root, check_frames=False))
    assert len(scans) == trajectories
    no_pair = 0
    for scan in scans:
        expected = independent_extraction(scan.traj_path)
        if expected is None:
            no_pair += 1
            assert scan.status == "no_pickup_put_pair" and expected is None and scan.alfred_split == "train"
            assert scan.episode.object_sliced
            continue
        assert scan.status == "ok", scan.message
        record = scan_record(scan)
        for key in (
            "scene",
            "object_type",
            "receptacle_type",
            "target_image",
            "destination_image",
            "target_box",
            "destination_box",
            "n_instructions",
        ):
            assert record[key] == expected[key], (scan.episode_id, key)
        assert record["receptacle_type"] == expected["parent_target"]
    assert no_pair == without_pair


@pytest.mark.slow
@pytest.mark.parametrize(("root", "trajectories", "without_pair"), REAL_ROOTS)
def test_real_masks_agree_with_point_and_bbox(root, trajectories, without_pair):
    for scan in walk_episodes(root, check_frames=False):
        if scan.pair is None:
            continue
        for interaction, box in ((scan.pair.pickup, scan.pair.target_box), (scan.pair.put, scan.pair.destination_box)):
            mask = decode_rle(interaction.mask_rle)
            x, y = interaction.point
            assert mask[y, x], scan.episode_id
            bx1, by1, bx2, by2 = interaction.bbox  # x2 inclusive, y one row lower than the mask
            assert box == (bx1, by1 - 1, bx2 + 1, by2), scan.episode_id
