"""Walking an ALFRED root: the split folders, every episode reported with a reason, the frame files, and frame
headers read before decoding."""

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import (
    FIXTURES,
    SIMPLE,
    lying_image,
    make_traj,
    write_traj,
)
from PIL import Image

from alfredfc.alfred.files import header_size
from alfredfc.alfred.frames import frame_file_name, frame_path, load_frame
from alfredfc.alfred.types import ALL_SPLITS
from alfredfc.alfred.walk import find_split_dirs, walk_episodes
from alfredfc.cli import main
from alfredfc.errors import AlfredRootError, EpisodeError

# --- layout --------------------------------------------------------------------------------------------------------


def test_find_split_dirs_accepts_the_folder_or_its_parent(tmp_path):
    (tmp_path / "json_2.1.0" / "train").mkdir(parents=True)
    (tmp_path / "json_2.1.0" / "tests_seen").mkdir()
    assert find_split_dirs(tmp_path) == {
        "train": tmp_path / "json_2.1.0" / "train",
        "tests_seen": tmp_path / "json_2.1.0" / "tests_seen",
    }
    assert find_split_dirs(tmp_path / "json_2.1.0")["train"] == tmp_path / "json_2.1.0" / "train"
    (tmp_path / "full_2.1.0" / "train").mkdir(parents=True)
    assert find_split_dirs(tmp_path)["train"] == tmp_path / "full_2.1.0" / "train"  # the one with frames wins
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "json_2.1.0" / "train")):
        find_split_dirs(tmp_path / "json_2.1.0" / "train")


def test_an_unknown_split_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "json_2.1.0" / "train").mkdir(parents=True)
    with pytest.raises(AlfredRootError, match=r"unknown ALFRED split\(s\) \['bogus'\]"):
        list(walk_episodes(tmp_path, ("train", "bogus")))
    assert (
        main(["detector", "train", "--alfred-root", str(tmp_path), "--out", str(tmp_path / "det"), "--splits", "bogus"])
        == 1
    )
    assert capsys.readouterr().err.startswith("alfredfc detector train: error: unknown ALFRED split(s) ['bogus']")


def test_walk_reports_every_episode_with_a_reason(tmp_path):
    root = tmp_path / "json_2.1.0"
    good = "pick_and_place_simple-Apple-None-Desk-307"
    write_traj(root, "train", good, "trial_T1", make_traj(SIMPLE))
    write_traj(root, "train", good, "trial_T2", "{broken")
    (root / "train" / good / "trial_T3").mkdir()
    os.symlink("trial_T4", root / "train" / good / "trial_T4")  # a symlink loop
    write_traj(root, "train", good, "trial_T5", make_traj(SIMPLE, task_type="pick_two_obj_and_place"))
    write_traj(root, "valid_seen", good, "trial_T1", make_traj(SIMPLE))  # same trial id again
    write_traj(
        root, "train", "pick_two_obj_and_place-Apple-None-Desk-307", "trial_T6", make_traj(SIMPLE)
    )  # not selected
    (root / "train" / "README.txt").write_text("not an episode")
    test_file = {"scene": {"scene_num": 1}, "task_id": "trial_T7", "turk_annotations": {"anns": []}}
    (root / "tests_seen" / "trial_T7").mkdir(parents=True)
    (root / "tests_seen" / "trial_T7" / "traj_data.json").write_text(json.dumps(test_file))
    scans = list(walk_episodes(tmp_path, splits=ALL_SPLITS, check_frames=False))
    statuses = {s.episode_id: s.status for s in scans}
    assert statuses == {
        "tests_seen/trial_T7": "no_plan",
        f"train/{good}/trial_T1": "ok",
        f"train/{good}/trial_T2": "bad_json",
        f"train/{good}/trial_T3": "missing_json",
        f"train/{good}/trial_T4": "unreadable",
        f"train/{good}/trial_T5": "task_type_mismatch",
        f"valid_seen/{good}/trial_T1": "duplicate_trial",
    }
    assert [s.episode_id for s in scans] == sorted(statuses)
    ok = scans[1]
    assert ok.pair is not None and ok.traj_sha256 and not ok.frames_present and ok.message == ""
    assert all(s.message for s in scans if s.status != "ok")
    assert [s.status for s in walk_episodes(tmp_path, splits=("train",), check_frames=False)][:1] == ["ok"]


# --- frames --------------------------------------------------------------------------------------------------------


def write_frame(path, size=300, value=(10, 20, 30)):
    path.parent.mkdir(parents=True, exist_ok=True)
    image = np.zeros((size, size, 3), np.uint8)
    image[:] = value  # BGR on disk
    assert cv2.imwrite(str(path), image)


def test_frame_names_map_to_files_on_disk(tmp_path):
    assert frame_file_name("000000047.png", None) == "000000047.jpg"
    assert frame_file_name("000000047.png", tmp_path) == "000000047.jpg"  # nothing there: the download's name
    write_frame(tmp_path / "000000047.png")
    assert frame_file_name("000000047.png", tmp_path) == "000000047.png"
    write_frame(tmp_path / "000000047.jpg")
    assert frame_file_name("000000047.png", tmp_path) == "000000047.jpg"


def test_walk_checks_only_the_two_frames(tmp_path):
    root = tmp_path / "full_2.1.0"
    path = write_traj(root, "train", "pick_and_place_simple-Apple-None-Desk-307", "trial_T1", make_traj(SIMPLE))
    (scan,) = walk_episodes(tmp_path, check_frames=True)
    assert scan.status == "missing_frame" and "raw_images" in scan.message
    raw = path.parent / "raw_images"
    pair = scan.pair
    write_frame(raw / ("%09d.jpg" % pair.target_image_index))
    write_frame(raw / ("%09d.png" % pair.destination_image_index))  # .png accepted; the rest of raw_images pruned
    (scan,) = walk_episodes(tmp_path, check_frames=True)
    assert scan.status == "ok" and scan.frames_present
    assert scan.pair.destination_image == "%09d.png" % pair.destination_image_index
    assert frame_path(scan.pair.episode, pair.target_image_index) == raw / ("%09d.jpg" % pair.target_image_index)
    (raw / ("%09d.jpg" % pair.target_image_index)).write_bytes(b"")
    (scan,) = walk_episodes(tmp_path, check_frames=True)
    assert scan.status == "bad_frame" and scan.frames_present
    (scan,) = walk_episodes(tmp_path, check_frames=False)
    assert scan.status == "ok"


def test_load_frame(tmp_path):
    write_frame(tmp_path / "a.png", value=(10, 20, 30))
    image = load_frame(tmp_path / "a.png")
    assert image.shape == (300, 300, 3) and image.dtype == np.uint8 and tuple(image[0, 0]) == (30, 20, 10)  # RGB
    write_frame(tmp_path / "big.png", size=600)
    assert load_frame(tmp_path / "big.png").shape == (300, 300, 3)
    cv2.imwrite(str(tmp_path / "wide.png"), np.zeros((300, 400, 3), np.uint8))
    (tmp_path / "empty.jpg").write_bytes(b"")
    (tmp_path / "corrupt.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    for name, reason in [
        ("wide.png", "bad_frame_size"),
        ("empty.jpg", "bad_frame"),
        ("corrupt.jpg", "bad_frame"),
        ("none.jpg", "missing_frame"),
    ]:
        with pytest.raises(EpisodeError) as error:
            load_frame(tmp_path / name)
        assert error.value.reason == reason and name in error.value.message


REAL_FRAMES = sorted((FIXTURES / "alfred-real-frames").rglob("*.[jp][pn]g"))


def _pil_written(tmp_path: Path) -> list[Path]:
    """Frames written by Pillow in the kinds a download may hold: progressive and grey JPEG, 16-bit grey, RGBA and
    palette PNG, a 600x600 replay-sized frame."""
    colour = Image.fromarray(np.random.default_rng(3).integers(0, 256, (300, 300, 3), dtype=np.uint8))
    kinds = {
        "progressive.jpg": (colour, {"progressive": True, "quality": 90}),
        "grey.jpg": (colour.convert("L"), {}),
        "sixteen.png": (Image.fromarray(np.full((300, 300), 257 * 9, np.uint16)), {}),
        "rgba.png": (colour.convert("RGBA"), {}),
        "palette.png": (colour.convert("P"), {}),
        "replay.png": (colour.resize((600, 600)), {}),
    }
    for name, (image, options) in kinds.items():
        image.save(tmp_path / name, **options)
    return [tmp_path / name for name in kinds]


def test_the_header_size_is_pillows_and_the_decoded_size(tmp_path):
    """On the real frames and masks and on Pillow's files, the size read from the header (without decoding) is what
    Pillow's header reader and the decoder say."""
    paths = [*REAL_FRAMES, *_pil_written(tmp_path)]
    assert len(REAL_FRAMES) >= 18
    for path in paths:
        data = path.read_bytes()
        decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED).shape[:2]
        with Image.open(path) as image:
            assert header_size(data, path.suffix) == image.size == decoded[::-1], path
    assert [load_frame(path).shape for path in paths[-6:]] == [(300, 300, 3)] * 6


# (encoded as, the size the header claims): the acceptance's 40000 x 30000 in both kinds, then more lies
LYING_HEADERS = [
    (".png", 40000, 30000),
    (".jpg", 40000, 30000),
    (".png", 30000, 30000),
    (".jpg", 65535, 65535),
    (".png", 2049, 2049),
    (".jpg", 300, 40000),
    (".png", 2**31 - 1, 2**31 - 1),
]


@pytest.mark.parametrize(("extension", "width", "height"), LYING_HEADERS)
def test_a_frame_whose_header_claims_a_huge_size_is_refused_without_decoding(
    tmp_path, monkeypatch, extension, width, height
):
    pixels = np.random.default_rng(width).integers(0, 256, (300, 300, 3), dtype=np.uint8)
    ok, data = cv2.imencode(extension, pixels)
    path = tmp_path / f"lying{extension}"
    path.write_bytes(lying_image(data.tobytes(), width, height))
    assert ok and path.stat().st_size < 300 * 300 * 4 and header_size(path.read_bytes(), extension) == (width, height)

    def decoded(*args):
        raise AssertionError("decoded a frame whose header was refused")

    monkeypatch.setattr(cv2, "imdecode", decoded)
    with pytest.raises(EpisodeError) as error:
        load_frame(path)
    assert error.value.reason == "bad_frame_size", error.value.message
    assert error.value.message.startswith(f"{path}: its header claims {width}x{height}"), error.value.message


def test_a_header_that_tells_the_truth_reads_as_before(tmp_path):
    pixels = np.random.default_rng(1).integers(0, 256, (300, 300, 3), dtype=np.uint8)
    for extension in (".png", ".jpg"):
        data = cv2.imencode(extension, pixels)[1].tobytes()
        (tmp_path / f"a{extension}").write_bytes(data)
        (tmp_path / f"b{extension}").write_bytes(lying_image(data, 300, 300))
        assert (load_frame(tmp_path / f"a{extension}") == load_frame(tmp_path / f"b{extension}")).all()
    (tmp_path / "no-sof.jpg").write_bytes(b"\xff\xd8\xff\xda" + bytes(40) + b"\xff\xd9")
    with pytest.raises(EpisodeError, match="no JPG header giving the image's size") as error:
        load_frame(tmp_path / "no-sof.jpg")
    assert error.value.reason == "bad_frame"
