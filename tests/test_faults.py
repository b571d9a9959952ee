"""Bad inputs: a root with one fault planted in each of many episodes builds, rejects exactly those episodes with
the right reason, and gives the other episodes byte for byte what a build of the root without them gives."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import pytest

from alfredfc.alfred.walk import EpisodeScan, walk_episodes
from alfredfc.build.write import read_jsonl, sha256_file
from alfredfc.cli import main
from conftest import build_args

WITH_TESTS = ("--set", 'source.alfred_splits=["train", "valid_seen", "valid_unseen", "tests_seen"]')
NON_ASCII = "Lege den Würfel in die Schublade — 把它放进抽屉 ✓"


def _edit_json(scan: EpisodeScan, edit) -> None:
    data = json.loads(scan.traj_path.read_bytes())
    edit(data)
    scan.traj_path.write_text(json.dumps(data, ensure_ascii=False), encoding="utf-8")


def _frame(scan: EpisodeScan, index: int) -> Path:
    return scan.traj_path.parent / "raw_images" / f"{index:09d}.jpg"


def _mask_past_the_frame(data: dict) -> None:
    pickup = next(a for a in data["plan"]["low_actions"] if a["api_action"]["action"] == "PickupObject")
    pickup["discrete_action"]["args"]["mask"] = [[89990, 50]]


def _put_without_pickup(data: dict) -> None:
    pickup = next(a for a in data["plan"]["low_actions"] if a["api_action"]["action"] == "PickupObject")
    pickup["api_action"]["action"] = pickup["discrete_action"]["action"] = "OpenObject"


def _resized_frame(scan: EpisodeScan, width: int, height: int) -> None:
    path = _frame(scan, scan.pair.target_image_index)
    image = cv2.imread(str(path))
    assert cv2.imwrite(str(path), cv2.resize(image, (width, height), interpolation=cv2.INTER_LINEAR))


def _unreadable(scan: EpisodeScan) -> None:
    """A traj_data.json that cannot be read (root reads any mode, so a directory stands in for chmod 000)."""
    scan.traj_path.unlink()
    scan.traj_path.mkdir()


# fault name -> (what it does to one episode, the reason it must be rejected with; None: the episode is usable)
FAULTS = {
    "malformed_json": (lambda s: s.traj_path.write_bytes(b'{"task_id": "x", "plan": [,]}'), "bad_json"),
    "truncated_json": (lambda s: s.traj_path.write_bytes(s.traj_path.read_bytes()[:2000]), "bad_json"),
    "missing_key": (lambda s: _edit_json(s, lambda d: d.pop("pddl_params")), "missing_key"),
    "wrong_type": (lambda s: _edit_json(s, lambda d: d["scene"].update(scene_num="fourteen")), "bad_value"),
    "mask_past_the_frame": (lambda s: _edit_json(s, _mask_past_the_frame), "bad_mask"),
    "put_without_pickup": (lambda s: _edit_json(s, _put_without_pickup), "no_pickup_put_pair"),
    "missing_frame": (lambda s: _frame(s, s.pair.destination_image_index).unlink(), "missing_frame"),
    "zero_byte_jpeg": (lambda s: _frame(s, s.pair.target_image_index).write_bytes(b""), "bad_frame"),
    "corrupt_jpeg": (lambda s: _frame(s, s.pair.target_image_index).write_bytes(b"\xff\xd8\xff" + bytes(500)),
                     "bad_frame"),
    "non_square_frame": (lambda s: _resized_frame(s, 600, 400), "bad_frame_size"),
    "empty_annotations": (lambda s: _edit_json(s, lambda d: d["turk_annotations"].update(anns=[])),
                          "no_annotations"),
    "missing_annotations": (lambda s: _edit_json(s, lambda d: d.pop("turk_annotations")), "missing_key"),
    "unreadable_file": (_unreadable, "unreadable"),
    # found only when the extract stage reads the frames and replay masks beyond the pair's two frames
    "missing_put_frame": (lambda s: _frame(s, s.pair.put.first_image).unlink(), "missing_frame"),
    "corrupt_instance_mask": (lambda s: (s.traj_path.parent / "instance_masks" /
                                         f"{s.pair.destination_image_index:09d}.png").write_bytes(b"not a png"),
                              "bad_instance_mask"),
}
# odd but usable: a 600x600 replay-sized frame is scaled to 300x300, non-ASCII instructions are kept as they are
USABLE = (lambda s: _resized_frame(s, 600, 600),
          lambda s: _edit_json(s, lambda d: d["turk_annotations"]["anns"][0].update(task_desc=NON_ASCII)))


@pytest.fixture(scope="module")
def roots(synth_root, tmp_path_factory):
    """(faulty root, clean root = the faulty root without its rejected episodes, {episode id: expected reason})."""
    base = tmp_path_factory.mktemp("faults")
    faulty = base / "faulty"
    shutil.copytree(synth_root, faulty, symlinks=True)
    scans = list(walk_episodes(faulty))
    train = [s for s in scans if s.alfred_split == "train"]
    valid = [s for s in scans if s.alfred_split != "train"]
    spared = train[-3:] + valid[-2:]  # episodes kept usable in each split, so that every split has samples
    planted = train[:-3] + valid[:-2]
    assert len(planted) >= len(FAULTS), "the synthetic root is too small for one fault per episode"
    expected = {}
    for scan, (plant, reason) in zip(planted, FAULTS.values()):
        plant(scan)
        expected[scan.episode_id] = reason
    for scan, plant in zip(spared[-2:], USABLE):
        plant(scan)
    train_dir = faulty / "full_2.1.0" / "train"
    kept = spared[0]  # a clean episode, duplicated under a task dir that sorts after it
    duplicate = train_dir / "pick_and_place_simple-Zebra-None-Shelf-1" / kept.traj_path.parent.name
    shutil.copytree(kept.traj_path.parent, duplicate)
    expected[f"train/{duplicate.parent.name}/{duplicate.name}"] = "duplicate_trial"
    loop = train_dir / kept.episode.task_dir / "trial_loop"
    loop.symlink_to(loop.name)
    expected[f"train/{kept.episode.task_dir}/trial_loop"] = "unreadable"
    outside = base / "elsewhere" / "trial_outside"
    shutil.copytree(spared[1].traj_path.parent, outside)
    (train_dir / kept.episode.task_dir / "trial_outside").symlink_to(outside)
    expected[f"train/{kept.episode.task_dir}/trial_outside"] = "external_symlink"
    test_trial = faulty / "full_2.1.0" / "tests_seen" / "trial_T20190909_000000_000000"
    test_trial.mkdir(parents=True)
    test_trial.joinpath("traj_data.json").write_text(json.dumps(
        {"scene": {"scene_num": 1}, "task_id": test_trial.name, "turk_annotations": {"anns": []}}))
    expected[f"tests_seen/{test_trial.name}"] = "no_plan"

    clean = base / "clean"
    shutil.copytree(faulty, clean, symlinks=True)
    for episode, reason in expected.items():
        if reason is not None:
            path = clean / "full_2.1.0" / episode
            shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()
    return faulty, clean, {episode: reason for episode, reason in expected.items() if reason is not None}


@pytest.fixture(scope="module")
def builds(roots, tmp_path_factory):
    faulty, clean, expected = roots
    base = tmp_path_factory.mktemp("fault-builds")
    codes = main(build_args(faulty, base / "faulty", *WITH_TESTS)), main(build_args(clean, base / "clean",
                                                                                    *WITH_TESTS))
    return codes, base / "faulty", base / "clean"


def test_each_faulty_episode_is_rejected_with_its_reason(roots, builds):
    _, _, expected = roots
    (faulty_code, _), faulty_out, _ = builds
    assert faulty_code == 0
    rejects = {r["episode"]: r for r in read_jsonl(faulty_out / "rejects.jsonl")}
    assert {episode: r["reason"] for episode, r in rejects.items()} == expected
    for episode, line in rejects.items():
        assert line["message"] and line["stage"] in ("scan", "extract"), line
    extract_stage = {r["reason"] for r in rejects.values() if r["stage"] == "extract"}
    assert extract_stage == {"missing_frame", "bad_instance_mask"}


def test_the_other_episodes_give_exactly_the_clean_build(builds):
    (faulty_code, clean_code), faulty_out, clean_out = builds
    assert faulty_code == clean_code == 0
    assert read_jsonl(clean_out / "rejects.jsonl") == []
    files = json.loads((clean_out / "manifest.json").read_text())["files"]
    assert set(json.loads((faulty_out / "manifest.json").read_text())["files"]) == set(files)
    for relative in files:
        if relative != "rejects.jsonl":
            assert sha256_file(faulty_out / relative) == sha256_file(clean_out / relative), relative


def test_odd_but_usable_inputs_are_kept(builds):
    _, faulty_out, _ = builds
    pairs = read_jsonl(faulty_out / "pairs.jsonl")
    texts = [i["text"] for p in pairs for i in p["instructions"]]
    assert NON_ASCII in texts
    samples = [s["instruction"] for split in ("train", "val", "test")
               for s in read_jsonl(faulty_out / "samples" / f"{split}.jsonl")]
    assert all(isinstance(text, str) for text in samples)
    sizes = {cv2.imread(str(faulty_out / p["images"]["target"])).shape[:2] for p in pairs}
    assert (600, 600) in sizes  # the target image is the source frame, bytes unchanged
    destination = cv2.imread(str(faulty_out / pairs[0]["images"]["destination"]))
    assert destination.shape == (300, 300, 3)


def test_the_warning_summary_and_strict(roots, tmp_path, capsys):
    faulty, _, expected = roots
    out = tmp_path / "strict"
    assert main(build_args(faulty, out, *WITH_TESTS, "--strict")) == 1
    error = capsys.readouterr().err
    assert "--strict" in error and f"{len(expected) - 2} episode(s) rejected" in error  # found by the scan
    assert not (out / "manifest.json").exists() and not (out / ".work" / "chunks").exists()


def test_the_summary_warns_about_rejects(roots, builds, capsys):
    faulty, _, expected = roots
    _, faulty_out, _ = builds
    assert main(build_args(faulty, faulty_out, *WITH_TESTS)) == 0  # finished: prints the summary again
    text = capsys.readouterr().out
    assert f"warning: {len(expected)} episode(s) not in the dataset" in text
    assert "bad_json 2" in text and "rejects.jsonl" in text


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
