"""`alfredfc scan` and `alfredfc manifest` end to end, on the real json_2.1.0 files when ../shared/alfred exists."""

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import SHARED, VENDORED_JSON, needs_shared

from alfredfc.alfred.pairs import PLACEMENT_TASK_TYPES
from alfredfc.cli import main
from alfredfc.paths import MANIFESTS_DIR

REAL_ROOT = SHARED / "alfred" / "json_2.1.0"
needs_real = needs_shared("alfred/json_2.1.0")
VENDORED_ROOT = VENDORED_JSON  # real, on every machine
SHIPPED_MANIFEST = MANIFESTS_DIR / "alfred-json_2.1.0-placements.jsonl"
# the whole askforalfred/alfred data/json_2.1.0 (commit f91f4c0c) when a developer has it (../shared has a part)
ALL_ROOT = Path(os.environ.get("ALFREDFC_ALFRED_ALL", "/nonexistent"))
SIX_TYPES = ",".join(PLACEMENT_TASK_TYPES)


def scan_json(capsys, *args):
    assert main(["scan", "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def copy_episodes(destination_root, count):
    """The first ``count`` (at most 4) vendored real train pick_and_place_simple trial folders, in the real layout."""
    trials = sorted((VENDORED_ROOT / "train").glob("pick_and_place_simple-*/*/traj_data.json"))[:count]
    copies = []
    for traj in trials:
        target = destination_root / "train" / traj.parent.parent.name / traj.parent.name
        target.mkdir(parents=True)
        shutil.copy(traj, target / "traj_data.json")
        copies.append(target)
    return copies


@pytest.mark.slow
@needs_real
def test_scan_reports_the_real_counts(capsys, tmp_path):
    report = scan_json(capsys, "--alfred-root", str(REAL_ROOT), "--jsonl", str(tmp_path / "episodes.jsonl"))
    counts = {
        split: (c["episodes"], c["pairs"], c["instructions"], c["frames_present"])
        for split, c in report["splits"].items()
    }
    assert counts == {"train": (1034, 1012, 3178, 0), "valid_seen": (46, 46, 142, 0), "valid_unseen": (30, 30, 100, 0)}
    assert report["splits"]["train"]["rejects"] == {"no_pickup_put_pair": 22}
    assert report["unusable_splits"] == {
        s: {"trajectories": 2, "rejects": {"no_plan": 2}} for s in ("tests_seen", "tests_unseen")
    }
    assert (
        report["manifest"]["matching"] == 1110
        and not report["manifest"]["missing"]
        and not report["manifest"]["modified"]
    )
    lines = [json.loads(line) for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert len(lines) == 1110 + 4
    ok = [line for line in lines if line["status"] == "ok"]
    assert len(ok) == 1088 and sum(line["n_instructions"] for line in ok) == 3178 + 142 + 100
    assert all(line["target_image"].endswith(".jpg") and len(line["target_box"]) == 4 for line in ok)
    assert main(["scan", "--alfred-root", str(REAL_ROOT.parent)]) == 0  # the parent folder, text output
    text = capsys.readouterr().out
    assert "1034" in text and "3178" in text and "no_pickup_put_pair" in text and "1110 matching" in text


@pytest.mark.slow
@needs_real
def test_manifest_command_reproduces_the_shipped_manifest(tmp_path, capsys):
    """../shared holds every pick_and_place_simple file and the valid splits of the other five types: those lines of
    the shipped manifest come back exactly, and nothing else does."""
    out = tmp_path / "manifest.jsonl"
    assert main(["manifest", "--alfred-root", str(REAL_ROOT), "--out", str(out)]) == 0
    made, shipped = out.read_text().splitlines(), SHIPPED_MANIFEST.read_text().splitlines()
    covered = [
        line for line in shipped if "/pick_and_place_simple-" in line or not line.startswith('{"episode": "train/')
    ]
    assert len(shipped) == 7408 + 30 and len(covered) == 1088 + 22 + (474 - 76) + 2
    assert set(covered) <= set(made) <= set(shipped)
    assert [line for line in made if line in set(covered)] == covered  # in walk order


@pytest.mark.slow
@pytest.mark.skipif(not (ALL_ROOT / "train").is_dir(), reason="ALFREDFC_ALFRED_ALL names no json_2.1.0 folder")
def test_manifest_command_on_every_real_file_is_the_shipped_manifest(tmp_path, capsys):
    out = tmp_path / "manifest.jsonl"
    assert main(["manifest", "--alfred-root", str(ALL_ROOT), "--out", str(out)]) == 0
    assert out.read_bytes() == SHIPPED_MANIFEST.read_bytes()


def test_scan_of_the_vendored_real_files_matches_the_shipped_manifest(capsys):
    report = scan_json(capsys, "--alfred-root", str(VENDORED_ROOT))
    counts = {split: (c["episodes"], c["pairs"], c["rejects"]) for split, c in report["splits"].items()}
    assert counts == {"train": (4, 3, {"no_pickup_put_pair": 1}), "valid_seen": (1, 1, {}), "valid_unseen": (1, 1, {})}
    assert report["unusable_splits"] == {
        s: {"trajectories": 1, "rejects": {"no_plan": 1}} for s in ("tests_seen", "tests_unseen")
    }
    assert report["manifest"]["matching"] == 6 and not report["manifest"]["modified"]
    assert len(report["manifest"]["missing"]) == 1110 - 6
    report = scan_json(capsys, "--alfred-root", str(VENDORED_ROOT), "--task-types", SIX_TYPES)
    counts = {split: (c["episodes"], c["pairs"], c["rejects"]) for split, c in report["splits"].items()}
    # valid_seen: pick two (2 placements), movable receptacle (2: each Cup taken to the SinkBasin, one with its
    # Spoon already in it), cool, clean
    assert counts == {
        "train": (4, 3, {"no_pickup_put_pair": 1}),
        "valid_seen": (6, 7, {}),
        "valid_unseen": (2, 2, {}),
    }
    assert report["manifest"]["matching"] == 12 and not report["manifest"]["modified"]
    assert len(report["manifest"]["missing"]) == 6286 - 12


def test_scan_reports_missing_modified_and_unlisted_episodes(tmp_path, capsys):
    root = tmp_path / "json_2.1.0"
    first, second, _third, fourth = copy_episodes(root, 4)
    manifest = tmp_path / "manifest.jsonl"
    shutil.move(fourth, tmp_path / "later")
    assert main(["manifest", "--alfred-root", str(root), "--out", str(manifest)]) == 0
    assert "wrote 3 lines" in capsys.readouterr().out
    shutil.rmtree(first)
    (second / "traj_data.json").write_bytes((second / "traj_data.json").read_bytes() + b"\n")
    shutil.move(tmp_path / "later", fourth)
    report = scan_json(capsys, "--alfred-root", str(tmp_path), "--manifest", str(manifest))
    as_id = lambda trial: f"train/{trial.parent.name}/{trial.name}"
    assert report["manifest"]["matching"] == 1
    assert report["manifest"]["missing"] == [as_id(first)]
    assert report["manifest"]["modified"] == [as_id(second)]
    assert report["manifest"]["unlisted"] == [as_id(fourth)]
    shipped = scan_json(capsys, "--alfred-root", str(tmp_path))
    assert shipped["manifest"]["matching"] == 2 and shipped["manifest"]["modified"] == [as_id(second)]
    assert len(shipped["manifest"]["missing"]) == 1110 - 3 and as_id(first) in shipped["manifest"]["missing"]


def test_scan_counts_frames_present(tmp_path, capsys):
    (trial,) = copy_episodes(tmp_path / "full_2.1.0", 1)
    jsonl = tmp_path / "episodes.jsonl"
    report = scan_json(capsys, "--alfred-root", str(tmp_path), "--jsonl", str(jsonl))
    assert report["splits"]["train"]["frames_present"] == 0 and report["splits"]["train"]["rejects"] == {}
    record = json.loads(jsonl.read_text())
    for name in (record["target_image"], record["destination_image"]):
        (trial / "raw_images").mkdir(exist_ok=True)
        assert cv2.imwrite(str(trial / "raw_images" / name), np.full((300, 300, 3), 128, np.uint8))
    report = scan_json(capsys, "--alfred-root", str(tmp_path), "--check-frames")
    assert report["splits"]["train"]["frames_present"] == 1 and report["splits"]["train"]["rejects"] == {}
    (trial / "raw_images" / record["destination_image"]).unlink()
    report = scan_json(capsys, "--alfred-root", str(tmp_path), "--check-frames")
    assert report["splits"]["train"]["rejects"] == {"missing_frame": 1} and report["splits"]["train"]["pairs"] == 1


def test_scan_of_a_folder_without_alfred_names_it(tmp_path, capsys):
    assert main(["scan", "--alfred-root", str(tmp_path)]) == 2
    assert str(tmp_path) in capsys.readouterr().err
