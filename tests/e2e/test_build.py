"""End-to-end: `alfredfc build` through the CLI on synthetic roots, checked against the output contract."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import build_args

from alfredfc.alfred.walk import walk_episodes
from alfredfc.boxes import box_iou
from alfredfc.cli import main
from alfredfc.dataset.format import FRAMES, PAIR_FIELDS, REGIONS, SAMPLE_FIELDS, SPLITS, load_region_array, samples_file
from alfredfc.dataset.io import read_jsonl, sha256_file
from alfredfc.dataset.kinds import POSITIVE_KIND, SAMPLE_KINDS
from alfredfc.paths import RECIPES_DIR
from alfredfc.recipe import load_recipe
from alfredfc.recipe.build import BuildRecipe


def tree_digest(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): sha256_file(p) for p in sorted(root.rglob("*")) if p.is_file()}


def load(out: Path):
    manifest = json.loads((out / "manifest.json").read_text())
    pairs = read_jsonl(out / "pairs.jsonl")
    samples = {split: read_jsonl(out / samples_file(split)) for split in SPLITS}
    regions = {name: load_region_array(out, name) for name in REGIONS}
    return manifest, pairs, samples, regions


def test_build_writes_the_contract(built_dataset, synth_root):
    manifest, pairs, samples, regions = load(built_dataset)
    assert manifest["format_version"] == 3 and manifest["created_by"].startswith("alfredfc ")
    assert manifest["recipe"]["regions"]["source"] == "oracle"
    assert len(manifest["source"]["fingerprint"]) == 64
    for relative, digest in manifest["files"].items():
        assert sha256_file(built_dataset / relative) == digest, relative
    assert not (built_dataset / ".work").exists()

    rows = len(regions["iou"])
    for name, array in REGIONS.items():
        assert regions[name].shape == (rows, *array.shape), name
        assert regions[name].dtype == array.dtype_of(manifest["features_dtype"]), name
    assert regions["features"].dtype == np.float32 and np.isfinite(regions["features"]).all()

    scans = {s.episode_id: s for s in walk_episodes(synth_root) if s.status == "ok"}
    assert pairs and all(set(p) == set(PAIR_FIELDS) for p in pairs)
    for index, pair in enumerate(pairs):
        assert pair["pair_index"] == index
        truth = scans[pair["episode"]].pair
        assert pair["target_image"] == truth.target_image and pair["destination_image"] == truth.destination_image
        assert tuple(pair["target_box"]) == tuple(truth.target_box)
        assert pair["mask_method"] == "replay" and pair["mask_confidence"] == 1.0 and not pair["mask_uncertain"]
        for code, frame in enumerate(FRAMES):
            start, stop = pair[f"{frame}_regions"]
            assert (regions["pair_index"][start:stop] == index).all() and (regions["frame"][start:stop] == code).all()
            ious = box_iou(np.asarray(regions["boxes"][start:stop]), np.asarray([pair[f"{frame}_box"]]))[:, 0]
            np.testing.assert_allclose(regions["iou"][start:stop], ious, atol=1e-6)
            assert (built_dataset / pair["images"][frame]).is_file()

    counts = manifest["counts"]
    episode_split = {}
    for split, lines in samples.items():
        assert all(set(s) == set(SAMPLE_FIELDS) and s["split"] == split for s in lines)
        assert sum(s["y"] for s in lines) * 2 == len(lines), f"{split} is not balanced"
        assert counts[split]["samples"] == len(lines)
        for s in lines:
            assert s["y"] == (s["y_targ"] and s["y_dest"])
            assert regions["iou"][s["target_region"]] == pytest.approx(s["target_iou"], abs=1e-6)
            if s["y_targ"]:
                assert s["target_iou"] >= 0.7
            if s["y_dest"]:
                assert s["destination_iou"] >= 0.7
            if SAMPLE_KINDS[s["negative_kind"]].regions is None:  # the paper: clear misses as both candidates
                assert s["target_iou"] <= 0.3 and s["destination_iou"] <= 0.3
            if not s["y"]:  # the paper's counts: every negative is wrong in both modes
                assert (s["y_targ"], s["y_dest"]) == (0, 0)
            assert episode_split.setdefault(s["episode"], split) == split, "an episode is in two splits"
        assert 3 * sum(s["destination_iou"] <= 0.3 for s in lines) >= len(lines), f"{split}: destination misses"
    shares = load_recipe(RECIPES_DIR / "demo.toml", BuildRecipe).samples.negative_kinds
    drawn = {kind for kind, share in shares.items() if share}
    assert {s["negative_kind"] for lines in samples.values() for s in lines} == {POSITIVE_KIND.name, *drawn}
    for s in samples["test"]:
        assert s["episode"].startswith(("valid_seen/", "valid_unseen/"))
    for split in ("train", "val"):
        assert all(s["episode"].startswith("train/") for s in samples[split])
    ids = [s["sample_id"] for lines in samples.values() for s in lines]
    assert len(ids) == len(set(ids))
    triples = [
        (s["instruction"], s["target_region"], s["destination_region"]) for lines in samples.values() for s in lines
    ]
    assert len(triples) == len(set(triples))

    in_dataset = {s["episode"] for lines in samples.values() for s in lines}
    rejected = {r["episode"] for r in read_jsonl(built_dataset / "rejects.jsonl")}
    assert in_dataset.isdisjoint(rejected)
    assert in_dataset | rejected == {s.episode_id for s in walk_episodes(synth_root)}


def test_the_placed_object_is_masked_out(built_dataset, synth_root):
    """The destination image is the source after-place frame with exactly the placed object's pixels zeroed: those
    of its colour in the replay's instance mask of that frame (a synthetic replay lines up with raw_images/)."""
    import cv2

    for pair in read_jsonl(built_dataset / "pairs.jsonl")[:3]:
        episode = synth_root / "full_2.1.0" / pair["episode"]
        put = next(
            a["api_action"]
            for a in json.loads((episode / "traj_data.json").read_text())["plan"]["low_actions"]
            if a["api_action"]["action"] == "PutObject"
        )
        table = json.loads((episode / "augmented_traj_data.json").read_text())["scene"]["color_to_object_type"]
        colours = [
            tuple(int(c) for c in re.findall(r"\d+", key))
            for key, value in table.items()
            if value["objectID"] == put["objectId"]
        ]
        instance = cv2.imread(str(episode / "instance_masks" / f"{Path(pair['destination_image']).stem}.png"))
        instance = cv2.resize(instance, (300, 300), interpolation=cv2.INTER_NEAREST)
        placed = np.any([(instance == colour).all(axis=2) for colour in colours], axis=0)
        source = cv2.imread(str(episode / "raw_images" / pair["destination_image"]))
        image = cv2.imread(str(built_dataset / pair["images"]["destination"]))
        assert image.shape == (300, 300, 3) and placed.sum() > 20, pair["episode"]
        assert not image[placed].any(), pair["episode"]  # zero fill where the object was
        assert np.array_equal(image[~placed], source[~placed]), pair["episode"]  # and nowhere else


@pytest.mark.slow
def test_two_builds_are_byte_identical_and_a_rerun_is_a_no_op(built_dataset, synth_root, tmp_path):
    out = tmp_path / "again"
    assert main(build_args(synth_root, out)) == 0
    assert tree_digest(out) == tree_digest(built_dataset)
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    assert main(build_args(synth_root, out)) == 0
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before


@pytest.mark.slow
def test_another_seed_gives_other_splits(built_dataset, synth_root, tmp_path):
    out = tmp_path / "seed1"
    assert main(build_args(synth_root, out, "--seed", "1")) == 0
    assert read_jsonl(out / "samples" / "train.jsonl") != read_jsonl(built_dataset / "samples" / "train.jsonl")


@pytest.mark.slow
def test_a_killed_build_resumes_to_the_same_bytes(built_dataset, synth_root, tmp_path):
    out = tmp_path / "killed"
    process = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from alfredfc.cli import main; sys.exit(main())",
            *build_args(synth_root, out),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    first_chunk = out / ".work" / "chunks" / "000000.json"
    deadline = time.monotonic() + 120
    while not first_chunk.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.poll() is None, "the build finished before it could be interrupted"
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert not (out / "manifest.json").exists()
    assert main(build_args(synth_root, out, "--seed", "3")) == 1, "other arguments must not reuse this work"
    assert main(build_args(synth_root, out)) == 0
    assert tree_digest(out) == tree_digest(built_dataset)


@pytest.mark.slow
def test_refuses_a_foreign_folder_unless_forced(synth_root, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    assert main(build_args(synth_root, out, "--limit", "4")) == 1
    assert main(build_args(synth_root, out, "--limit", "4", "--force")) == 0
    assert (out / "notes.txt").read_text() == "my notes"
    assert len(read_jsonl(out / "pairs.jsonl")) <= 4


def test_missing_detector_weights_is_a_clear_error(synth_root, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty-torch-home"))
    code = main(["build", "--alfred-root", str(synth_root), "--out", str(tmp_path / "o"), "--limit", "2"])
    assert code == 1
    error = capsys.readouterr().err
    assert "fasterrcnn_resnet50_fpn_coco" in error and "--detector-weights" in error


@pytest.mark.slow
def test_amp_build_on_cpu_records_bfloat16_and_keeps_float32_features(synth_root, tmp_path):
    """`--set detector.amp=true` on the CPU: the manifest says bfloat16, features stay float32 and near a float32
    build."""
    small = ("--set", 'detector.backbone="resnet18"', "--limit", "4")
    exact, mixed = tmp_path / "float32", tmp_path / "amp"
    assert main(build_args(synth_root, exact, *small)) == 0
    assert main(build_args(synth_root, mixed, *small, "--set", "detector.amp=true")) == 0
    (exact_manifest, _, _, exact_regions), (mixed_manifest, _, _, mixed_regions) = load(exact), load(mixed)
    assert exact_manifest["detector"]["amp"] == "off"
    assert mixed_manifest["detector"]["amp"] == "bfloat16 backbone+FPN"
    a, b = np.asarray(exact_regions["features"]), np.asarray(mixed_regions["features"])
    assert b.dtype == np.float32 and a.shape == b.shape
    assert 0 < np.abs(a - b).max() <= 0.05 * np.abs(a).max()
    assert np.array_equal(exact_regions["boxes"], mixed_regions["boxes"])  # the oracle's boxes: the same regions
