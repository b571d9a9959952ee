"""Bad inputs: a root with one fault planted in each of many episodes builds, rejects exactly those episodes with
the right reason and a message naming the file, and gives the other episodes byte for byte what a build of the
root without them gives; every episode folder ends in exactly one of pairs.jsonl and rejects.jsonl."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import (
    SYNTH_SEED,
    assert_every_episode_accounted_for,
    augmented_traj,
    build_args,
    cli_environment,
    lying_image,
    raw_frame,
)

from alfredfc.alfred.types import ALL_SPLITS
from alfredfc.alfred.walk import EpisodeScan, walk_episodes
from alfredfc.cli import main
from alfredfc.dataset.io import read_jsonl, sha256_file
from alfredfc.names import is_utf8, printable

FAULT_EPISODES = 64  # one fault per episode, 7 kept usable

# every usable pair gives samples (none trimmed away), so that rejects.jsonl holds exactly the planted faults
WITH_TESTS = (
    "--set",
    'source.alfred_splits=["train", "valid_seen", "valid_unseen", "tests_seen"]',
    "--set",
    "split.sizes.train=400",
    "--set",
    "split.sizes.val=200",
    "--set",
    "split.sizes.test=200",
)
NON_ASCII = "Lege den Würfel in die Schublade — 把它放进抽屉 ✓"


def _edit_json(scan: EpisodeScan, edit, ascii_only: bool = False) -> None:
    """``ascii_only``: non-ASCII as JSON escapes, so that a lone surrogate is written as ``\\ud83d``."""
    data = json.loads(scan.traj_path.read_bytes())
    edit(data)
    scan.traj_path.write_text(json.dumps(data, ensure_ascii=ascii_only), encoding="utf-8")


def _instance_mask(scan: EpisodeScan) -> Path:
    return scan.traj_path.parent / "instance_masks" / f"{scan.pair.destination_image_index:09d}.png"


def _replace(path: Path, kind: str) -> None:
    """Put a directory, a FIFO or a dangling symlink where the file ``path`` was."""
    path.unlink()
    {
        "directory": path.mkdir,
        "fifo": lambda: os.mkfifo(path),
        "dangling": lambda: path.symlink_to(path.with_name("gone-" + path.name)),
    }[kind]()


def _rewrite_image(path: Path, change, extension: str | None = None) -> None:
    """``path`` rewritten as ``change(its pixels)``, encoded as ``extension`` (default: its own)."""
    ok, data = cv2.imencode(extension or path.suffix, change(cv2.imread(str(path), cv2.IMREAD_UNCHANGED)))
    assert ok
    path.write_bytes(data.tobytes())


def _image_past_the_plan(data: dict) -> None:
    """The after-place frame and every image after it get a low_idx beyond the plan (order kept)."""
    put = max(i for i, a in enumerate(data["plan"]["low_actions"]) if a["api_action"]["action"] == "PutObject")
    last = max(k for k, image in enumerate(data["images"]) if image["low_idx"] == put)
    for image in data["images"][last:]:
        image["low_idx"] = len(data["plan"]["low_actions"]) + 3


def _first_ann(field: str, value):
    return lambda d: d["turk_annotations"]["anns"][0].update({field: value})


def _set_run(action: str, runs: list) -> callable:
    """An edit giving the first ``action`` (PickupObject, PutObject) of the plan the RLE ``runs``."""

    def edit(data: dict) -> None:
        first = next(a for a in data["plan"]["low_actions"] if a["api_action"]["action"] == action)
        first["discrete_action"]["args"]["mask"] = runs

    return edit


def _colour_key_past_255(scan: EpisodeScan) -> None:
    data = json.loads(augmented_traj(scan).read_bytes())
    table = data["scene"]["color_to_object_type"]
    key = next(iter(table))
    table["(256, 0, 0)"] = table.pop(key)
    augmented_traj(scan).write_text(json.dumps(data))


def _as_png(path: Path, change, claimed: tuple[int, int] | None = None) -> None:
    """The frame ``path`` (.jpg) replaced by a .png of ``change(its pixels)`` (frames may be either), its header
    claiming the size ``claimed`` where given."""
    image = change(cv2.imread(str(path)))
    path.unlink()
    assert cv2.imwrite(str(path.with_suffix(".png")), image)
    if claimed:
        _lying(path.with_suffix(".png"), *claimed)


def _lying(path: Path, width: int, height: int) -> None:
    path.write_bytes(lying_image(path.read_bytes(), width, height))


def _with_alpha(value: int):
    def change(image):
        alpha = np.full(image.shape[:2], 255, np.uint8)
        alpha[::7, ::5] = value
        return np.dstack([image, alpha])

    return change


def _last_ann(field: str, value):
    return lambda d: d["turk_annotations"]["anns"][-1].update({field: value})


def _mask_past_the_frame(data: dict) -> None:
    pickup = next(a for a in data["plan"]["low_actions"] if a["api_action"]["action"] == "PickupObject")
    pickup["discrete_action"]["args"]["mask"] = [[89990, 50]]


def _put_without_pickup(data: dict) -> None:
    pickup = next(a for a in data["plan"]["low_actions"] if a["api_action"]["action"] == "PickupObject")
    pickup["api_action"]["action"] = pickup["discrete_action"]["action"] = "OpenObject"


def _resized_frame(scan: EpisodeScan, width: int, height: int) -> None:
    _resize_image(raw_frame(scan, scan.pair.target_image_index), width, height)


def _resize_image(path: Path, width: int, height: int) -> None:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert cv2.imwrite(str(path), cv2.resize(image, (width, height), interpolation=cv2.INTER_NEAREST))


def _unreadable(scan: EpisodeScan) -> None:
    """A traj_data.json that cannot be read (root reads any mode, so a directory stands in for chmod 000)."""
    scan.traj_path.unlink()
    scan.traj_path.mkdir()


# fault name -> (what it does to one episode, the reason it must be rejected with)
FAULTS = {
    "malformed_json": (lambda s: s.traj_path.write_bytes(b'{"task_id": "x", "plan": [,]}'), "bad_json"),
    "truncated_json": (lambda s: s.traj_path.write_bytes(s.traj_path.read_bytes()[:2000]), "bad_json"),
    "missing_key": (lambda s: _edit_json(s, lambda d: d.pop("pddl_params")), "missing_key"),
    "wrong_type": (lambda s: _edit_json(s, lambda d: d["scene"].update(scene_num="fourteen")), "bad_value"),
    "mask_past_the_frame": (lambda s: _edit_json(s, _mask_past_the_frame), "bad_mask"),
    "put_without_pickup": (lambda s: _edit_json(s, _put_without_pickup), "no_pickup_put_pair"),
    "missing_frame": (lambda s: raw_frame(s, s.pair.destination_image_index).unlink(), "missing_frame"),
    "zero_byte_jpeg": (lambda s: raw_frame(s, s.pair.target_image_index).write_bytes(b""), "bad_frame"),
    "corrupt_jpeg": (
        lambda s: raw_frame(s, s.pair.target_image_index).write_bytes(b"\xff\xd8\xff" + bytes(500)),
        "bad_frame",
    ),
    "non_square_frame": (lambda s: _resized_frame(s, 600, 400), "bad_frame_size"),
    "empty_annotations": (lambda s: _edit_json(s, lambda d: d["turk_annotations"].update(anns=[])), "no_annotations"),
    "missing_annotations": (lambda s: _edit_json(s, lambda d: d.pop("turk_annotations")), "missing_key"),
    "unreadable_file": (_unreadable, "unreadable"),
    # found only when the extract stage reads the frames and replay masks beyond the pair's two frames
    "missing_put_frame": (lambda s: raw_frame(s, s.pair.put.first_image).unlink(), "missing_frame"),
    "corrupt_instance_mask": (
        lambda s: (s.traj_path.parent / "instance_masks" / f"{s.pair.destination_image_index:09d}.png").write_bytes(
            b"not a png"
        ),
        "bad_instance_mask",
    ),
    # round two (issue 16): each of these lost, corrupted, hid or misreported an episode before
    "lone_surrogate": (
        lambda s: _edit_json(s, _first_ann("task_desc", "put it \ud83d away"), ascii_only=True),
        "bad_text",
    ),
    "image_past_the_plan": (lambda s: _edit_json(s, _image_past_the_plan), "bad_value"),
    "blank_instruction": (lambda s: _edit_json(s, _first_ann("task_desc", "   ")), "empty_instruction"),
    "json_is_a_fifo": (lambda s: _replace(s.traj_path, "fifo"), "unreadable"),
    "json_is_a_dangling_symlink": (lambda s: _replace(s.traj_path, "dangling"), "unreadable"),
    "empty_json": (lambda s: s.traj_path.write_bytes(b""), "bad_json"),
    "frame_is_a_directory": (
        lambda s: _replace(raw_frame(s, s.pair.destination_image_index), "directory"),
        "bad_frame",
    ),
    "frame_is_a_fifo": (lambda s: _replace(raw_frame(s, s.pair.target_image_index), "fifo"), "bad_frame"),
    "frame_is_a_dangling_symlink": (
        lambda s: _replace(raw_frame(s, s.pair.target_image_index), "dangling"),
        "bad_frame",
    ),
    "truncated_jpeg": (
        lambda s: raw_frame(s, s.pair.target_image_index).write_bytes(
            raw_frame(s, s.pair.target_image_index).read_bytes()[:3000]
        ),
        "bad_frame",
    ),
    "translucent_frame": (
        lambda s: _as_png(raw_frame(s, s.pair.destination_image_index), _with_alpha(128)),
        "bad_frame",
    ),
    "png_named_jpg": (
        lambda s: _rewrite_image(raw_frame(s, s.pair.destination_image_index), lambda image: image, ".png"),
        "bad_frame",
    ),
    "non_square_instance_mask": (
        lambda s: _rewrite_image(
            _instance_mask(s), lambda image: cv2.resize(image, (800, 600), interpolation=cv2.INTER_NEAREST)
        ),
        "bad_instance_mask",
    ),
    "sixteen_bit_instance_mask": (
        lambda s: _rewrite_image(
            _instance_mask(s),  # not 8-bit values x257
            lambda image: image.astype(np.uint16) * 256,
        ),
        "bad_instance_mask",
    ),
    "blank_instance_mask": (lambda s: _rewrite_image(_instance_mask(s), np.zeros_like), "bad_instance_mask"),
    "instance_mask_is_a_directory": (lambda s: _replace(_instance_mask(s), "directory"), "bad_instance_mask"),
    "missing_instance_mask": (lambda s: _instance_mask(s).unlink(), "missing_replay"),
    "missing_augmented_json": (lambda s: augmented_traj(s).unlink(), "missing_replay"),
    "augmented_json_is_a_directory": (lambda s: _replace(augmented_traj(s), "directory"), "bad_replay"),
    "empty_augmented_json": (lambda s: augmented_traj(s).write_bytes(b""), "bad_replay"),
    # round three (issue 27): integers outside the range their meaning allows, two in traj_data.json, one in the
    # replay's colour table; frames and masks too small to scale down; instructions with nothing visible
    "rle_run_of_length_2**63-1": (lambda s: _edit_json(s, _set_run("PickupObject", [[10, 2**63 - 1]])), "bad_mask"),
    "rle_run_starting_below_0": (lambda s: _edit_json(s, _set_run("PutObject", [[5, 3], [-(2**63), 1]])), "bad_mask"),
    "scene_num_2**64": (lambda s: _edit_json(s, lambda d: d["scene"].update(scene_num=2**64)), "bad_value"),
    "colour_key_past_255": (_colour_key_past_255, "bad_replay"),
    "one_pixel_target_frame": (lambda s: _resized_frame(s, 1, 1), "bad_frame_size"),
    "small_destination_frame": (
        lambda s: _resize_image(raw_frame(s, s.pair.destination_image_index), 150, 150),
        "bad_frame_size",
    ),
    "small_instance_mask": (lambda s: _resize_image(_instance_mask(s), 200, 200), "bad_instance_mask"),
    "invisible_instruction": (
        lambda s: _edit_json(s, _first_ann("task_desc", "\u200b\u2060\ufeff")),
        "empty_instruction",
    ),
    "invisible_last_instruction": (
        lambda s: _edit_json(s, _last_ann("task_desc", " \ufeff\u00ad\u200b ")),
        "empty_instruction",
    ),
    # round four (issue 33): a header that claims a size the file does not hold is refused before decoding
    "jpeg_claiming_40000x30000": (
        lambda s: _lying(raw_frame(s, s.pair.target_image_index), 40000, 30000),
        "bad_frame_size",
    ),
    "png_claiming_40000x30000": (
        lambda s: _as_png(raw_frame(s, s.pair.destination_image_index), lambda image: image, (40000, 30000)),
        "bad_frame_size",
    ),
    "put_frame_claiming_30000x30000": (
        lambda s: _lying(raw_frame(s, s.pair.put.first_image), 30000, 30000),
        "bad_frame_size",
    ),
    "instance_mask_claiming_40000x30000": (lambda s: _lying(_instance_mask(s), 40000, 30000), "bad_instance_mask"),
}
# found only when the extract stage reads the replay files and the frames beyond the pair's two
EXTRACT_STAGE = {
    "missing_put_frame",
    "corrupt_instance_mask",
    "non_square_instance_mask",
    "sixteen_bit_instance_mask",
    "blank_instance_mask",
    "instance_mask_is_a_directory",
    "missing_instance_mask",
    "missing_augmented_json",
    "augmented_json_is_a_directory",
    "empty_augmented_json",
    "colour_key_past_255",
    "small_instance_mask",
    "put_frame_claiming_30000x30000",
    "instance_mask_claiming_40000x30000",
}
# odd but usable: a 600x600 replay-sized frame is scaled to 300x300, non-ASCII instructions are kept as they are,
# pixels that convert exactly to 8-bit colour are read as that colour (grey, opaque alpha, 16-bit values x257)
USABLE = (
    lambda s: _rewrite_image(
        raw_frame(s, s.pair.target_image_index), lambda image: cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    ),
    lambda s: _as_png(raw_frame(s, s.pair.destination_image_index), _with_alpha(255)),
    lambda s: _rewrite_image(_instance_mask(s), lambda image: image.astype(np.uint16) * 257),
    lambda s: _resized_frame(s, 600, 600),
    lambda s: _edit_json(s, lambda d: d["turk_annotations"]["anns"][0].update(task_desc=NON_ASCII)),
)
NOT_UTF8 = (b"\xff\xfe", b"\xe9")  # a trial folder ending in these bytes, a task folder holding this one


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    """(faulty root, clean root = the faulty root without its rejected episodes, {episode id: expected reason})."""
    base = tmp_path_factory.mktemp("faults")
    faulty = base / "faulty"
    assert (
        main(
            [
                "synth",
                "--out",
                str(faulty),
                "--episodes",
                str(FAULT_EPISODES),
                "--seed",
                str(SYNTH_SEED),
                "--replay-masks",
            ]
        )
        == 0
    )
    scans = list(walk_episodes(faulty))
    train = [s for s in scans if s.alfred_split == "train"]
    valid = [s for s in scans if s.alfred_split != "train"]
    spared = train[-5:] + valid[-2:]  # episodes kept usable in each split, so that every split has samples
    planted = train[:-5] + valid[:-2]
    assert len(planted) >= len(FAULTS), "the synthetic root is too small for one fault per episode"
    expected = {}
    for scan, (name, (plant, reason)) in zip(planted, FAULTS.items()):
        plant(scan)
        expected[scan.episode_id] = reason
        STAGE_OF[scan.episode_id] = "extract" if name in EXTRACT_STAGE else "scan"
    for scan, plant in zip(spared[-len(USABLE) :], USABLE):
        plant(scan)
        KEPT.append(scan.episode_id)
    train_dir = faulty / "full_2.1.0" / "train"
    kept = spared[0]  # a clean episode, duplicated under a task dir that sorts after it
    duplicate = train_dir / "pick_and_place_simple-Zebra-None-Shelf-1" / kept.traj_path.parent.name
    shutil.copytree(kept.traj_path.parent, duplicate)
    expected[f"train/{duplicate.parent.name}/{duplicate.name}"] = "duplicate_trial"
    renamed = train_dir / "pick_and_place_simple-Yak-None-Shelf-2" / "trial_T20990101_000000_000000"
    shutil.copytree(spared[2].traj_path.parent, renamed)  # the same trial (task_id) under other folder names
    expected[f"train/{renamed.parent.name}/{renamed.name}"] = "duplicate_trial"
    loop = train_dir / kept.episode.task_dir / "trial_loop"
    loop.symlink_to(loop.name)
    expected[f"train/{kept.episode.task_dir}/trial_loop"] = "unreadable"
    outside = base / "elsewhere" / "trial_outside"
    shutil.copytree(spared[1].traj_path.parent, outside)
    (train_dir / kept.episode.task_dir / "trial_outside").symlink_to(outside)
    expected[f"train/{kept.episode.task_dir}/trial_outside"] = "external_symlink"
    trial = os.fsencode(kept.traj_path.parent)  # names that are not UTF-8: reported with each byte as \xNN
    for target in (
        trial + NOT_UTF8[0],
        os.fsencode(train_dir)
        + b"/pick_and_place_simple-Caf"
        + NOT_UTF8[1]
        + b"-None-Shelf-3/"
        + os.path.basename(trial),
    ):
        shutil.copytree(trial, target)
        expected[printable(os.fsdecode(target)).removeprefix(f"{faulty / 'full_2.1.0'}/")] = "bad_name"
    test_trial = faulty / "full_2.1.0" / "tests_seen" / "trial_T20190909_000000_000000"
    test_trial.mkdir(parents=True)
    test_trial.joinpath("traj_data.json").write_text(
        json.dumps({"scene": {"scene_num": 1}, "task_id": test_trial.name, "turk_annotations": {"anns": []}})
    )
    expected[f"tests_seen/{test_trial.name}"] = "no_plan"

    clean = base / "clean"
    planted_dirs = {faulty / "full_2.1.0" / episode for episode in expected}
    shutil.copytree(
        faulty,
        clean,
        symlinks=True,  # without them (a FIFO could not be copied anyway)
        ignore=lambda folder, names: [n for n in names if Path(folder) / n in planted_dirs or not is_utf8(n)],
    )
    return faulty, clean, expected


STAGE_OF: dict[str, str] = {}  # planted episode -> the stage that must reject it (set by the roots fixture)
KEPT: list[str] = []  # the episodes of USABLE


@pytest.fixture(scope="module")
def builds(roots, tmp_path_factory):
    faulty, clean, _expected = roots
    base = tmp_path_factory.mktemp("fault-builds")
    codes = main(build_args(faulty, base / "faulty", *WITH_TESTS)), main(build_args(clean, base / "clean", *WITH_TESTS))
    return codes, base / "faulty", base / "clean"


@pytest.mark.slow
def test_each_faulty_episode_is_rejected_with_its_reason(roots, builds):
    faulty, _, expected = roots
    (faulty_code, _), faulty_out, _ = builds
    assert faulty_code == 0
    rejects = {r["episode"]: r for r in read_jsonl(faulty_out / "rejects.jsonl")}
    assert {episode: r["reason"] for episode, r in rejects.items()} == expected
    for episode, line in rejects.items():
        assert line["message"] and line["stage"] == STAGE_OF.get(episode, "scan"), line
        if episode in STAGE_OF:  # the message names the file (or folder) of the fault, in its episode
            named = Path(line["message"].split(": ")[0])
            assert named.is_relative_to(faulty / "full_2.1.0" / episode), line


@pytest.mark.slow
def test_every_episode_is_in_pairs_or_rejects(roots, builds):
    faulty, _, _ = roots
    _, faulty_out, _ = builds
    assert_every_episode_accounted_for(faulty, faulty_out, ALL_SPLITS[:4])


@pytest.mark.slow
def test_the_other_episodes_give_exactly_the_clean_build(builds):
    (faulty_code, clean_code), faulty_out, clean_out = builds
    assert faulty_code == clean_code == 0
    assert read_jsonl(clean_out / "rejects.jsonl") == []
    files = json.loads((clean_out / "manifest.json").read_text())["files"]
    assert set(json.loads((faulty_out / "manifest.json").read_text())["files"]) == set(files)
    for relative in files:
        if relative != "rejects.jsonl":
            assert sha256_file(faulty_out / relative) == sha256_file(clean_out / relative), relative


@pytest.mark.slow
def test_odd_but_usable_inputs_are_kept(builds):
    _, faulty_out, _ = builds
    pairs = read_jsonl(faulty_out / "pairs.jsonl")
    texts = [i["text"] for p in pairs for i in p["instructions"]]
    assert NON_ASCII in texts
    samples = [
        s["instruction"]
        for split in ("train", "val", "test")
        for s in read_jsonl(faulty_out / "samples" / f"{split}.jsonl")
    ]
    assert all(isinstance(text, str) for text in samples)
    assert set(KEPT) <= {p["episode"] for p in pairs}
    sizes = {cv2.imread(str(faulty_out / p["images"]["target"])).shape[:2] for p in pairs}
    assert (600, 600) in sizes  # the target image is the source frame, bytes unchanged
    destination = cv2.imread(str(faulty_out / pairs[0]["images"]["destination"]))
    assert destination.shape == (300, 300, 3)


@pytest.mark.slow
def test_the_warning_summary_and_strict(roots, tmp_path, capsys):
    faulty, _, expected = roots
    out = tmp_path / "strict"
    assert main(build_args(faulty, out, *WITH_TESTS, "--strict")) == 1
    error = capsys.readouterr().err
    found_by_the_scan = len(expected) - sum(stage == "extract" for stage in STAGE_OF.values())
    assert "--strict" in error and f"{found_by_the_scan} episode(s) rejected" in error
    assert not (out / "manifest.json").exists() and not (out / ".work" / "chunks").exists()


@pytest.mark.slow
def test_the_summary_warns_about_rejects(roots, builds, capsys):
    faulty, _, expected = roots
    _, faulty_out, _ = builds
    assert main(build_args(faulty, faulty_out, *WITH_TESTS)) == 0  # finished: prints the summary again
    text = capsys.readouterr().out
    assert f"warning: {len(expected)} episode(s) not in the dataset" in text
    assert "bad_json 3" in text and "rejects.jsonl" in text


@pytest.mark.slow
def test_external_symlinks_are_followed_only_when_asked(roots, capsys):
    faulty, _, expected = roots
    outside = next(e for e, r in expected.items() if r == "external_symlink")
    assert {s.episode_id: s.status for s in walk_episodes(faulty)}[outside] == "external_symlink"
    followed = {s.episode_id: s.status for s in walk_episodes(faulty, follow_external_symlinks=True)}
    assert followed[outside] == "ok"
    for flags, count in (((), 1), (("--follow-symlinks",), 0)):
        capsys.readouterr()
        assert main(["scan", "--alfred-root", str(faulty), "--json", *flags]) == 0
        report = json.loads(capsys.readouterr().out)
        assert report["splits"]["train"]["rejects"].get("external_symlink", 0) == count


@pytest.mark.slow
def test_scan_and_build_do_not_wait_on_a_fifo(roots, tmp_path):
    faulty, _, expected = roots
    scan = subprocess.run(
        [sys.executable, "-m", "alfredfc.cli", "scan", "--alfred-root", str(faulty), "--json"],
        env=cli_environment(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert scan.returncode == 0, scan.stderr
    fifo = [e for e in expected if (faulty / "full_2.1.0" / e / "traj_data.json").is_fifo()]
    assert len(fifo) == 1 and json.loads(scan.stdout)["splits"][fifo[0].split("/")[0]]["rejects"]["unreadable"] >= 1
