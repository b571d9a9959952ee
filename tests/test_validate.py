"""``alfredfc validate``: clean on a sound output, and names every corruption planted in a copy."""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import pytest

from alfredfc.build.detect import box_geometry
from alfredfc.build.label import box_iou
from alfredfc.build.samples import PairCandidates, SampleConfig
from alfredfc.build.split import SplitConfig, make_splits
from alfredfc.build.write import (file_checksums, read_jsonl, write_bytes_atomic, write_json_atomic,
                                  write_jsonl_atomic, write_npy_atomic)
from alfredfc.cli import main

OBJECTS = ["Apple", "Mug", "Book", "Pencil", "SoapBar", "Kettle"]
RECEPTACLES = ["DiningTable", "Shelf", "SinkBasin", "Drawer", "Sofa"]
SIZES = {"train": 60, "val": 16, "test": 24}


def _frame_regions(rng, truth: np.ndarray) -> np.ndarray:
    """Boxes around a ground-truth box: two near hits (IoU >= 0.7), one middling, four misses."""
    x1, y1, x2, y2 = truth
    w, h = x2 - x1, y2 - y1
    hits = [truth + rng.uniform(-0.04, 0.04, 4) * [w, h, w, h] for _ in range(2)]
    middle = [truth + np.array([0.3 * w, 0, 0.3 * w, 0])]
    misses = []
    while len(misses) < 4:
        mx, my = rng.uniform(0, 220, 2)
        box = np.array([mx, my, mx + rng.uniform(20, 80), my + rng.uniform(20, 80)])
        if box_iou(box, truth)[0, 0] <= 0.2:
            misses.append(box)
    return np.clip(np.array(hits + middle + misses), 0, 300).astype(np.float32)


def write_contract_dataset(out: Path, seed: int = 0, pairs: int = 24) -> Path:
    """A small output in the README's format, sampled and split by the real make_splits."""
    rng = np.random.default_rng(seed)
    arrays = {k: [] for k in ("features", "boxes", "geometry", "scores", "classes", "pair_index", "frame", "iou")}
    pair_rows, candidates, row = [], [], 0
    for index in range(pairs):
        alfred_split = "train" if index < pairs * 2 // 3 else ("valid_seen", "valid_unseen")[index % 2]
        obj, rec = OBJECTS[index % len(OBJECTS)], RECEPTACLES[(index // 2) % len(RECEPTACLES)]
        episode = f"{alfred_split}/pick_and_place_simple-{obj}-None-{rec}-{index}/trial_T{index:04d}"
        # valid_seen shares scene 1 with train, as ALFRED's seen scenes do; valid_unseen has scenes of its own
        scene = {"train": index % 4 + 1, "valid_seen": 1, "valid_unseen": 20 + index % 3}[alfred_split]
        record = {"pair_index": index, "episode": episode, "alfred_split": alfred_split, "scene": scene,
                  "object_type": obj, "receptacle_type": rec, "target_image": "000000005.jpg",
                  "destination_image": "000000040.jpg", "mask_method": "instance_mask",
                  "instructions": [{"repeat_idx": k, "text": f"put the {obj.lower()} on the {rec.lower()} {k}"}
                                   for k in range(3)]}
        ious = {}
        for frame, name in enumerate(("target", "destination")):
            x, y = rng.uniform(20, 150, 2)
            truth = np.array([x, y, x + rng.uniform(50, 120), y + rng.uniform(50, 120)]).round()
            boxes = _frame_regions(rng, truth)
            iou = box_iou(boxes, truth)[:, 0].astype(np.float32)
            n = len(boxes)
            arrays["features"].append(rng.random((n, 1024), dtype=np.float32))
            arrays["boxes"].append(boxes)
            arrays["geometry"].append(box_geometry(boxes, 300, 300))
            arrays["scores"].append(np.linspace(0.99, 0.3, n, dtype=np.float32))
            arrays["classes"].append(rng.integers(1, 90, n))
            arrays["pair_index"].append(np.full(n, index, np.int32))
            arrays["frame"].append(np.full(n, frame, np.uint8))
            arrays["iou"].append(iou)
            record[f"{name}_box"] = truth.tolist()
            record[f"{name}_regions"] = [row, row + n]
            ious[name] = (np.arange(row, row + n), iou)
            row += n
            image = np.full((300, 300, 3), 90 + 20 * frame, np.uint8)
            x1, y1, x2, y2 = truth.astype(int)
            cv2.rectangle(image, (x1, y1), (x2 - 1, y2 - 1), (40, 200, 40), -1)
            ext = "jpg" if name == "target" else "png"
            relative = f"images/{index:06d}-{name}.{ext}"
            write_bytes_atomic(out / relative, cv2.imencode(f".{ext}", image)[1].tobytes())
            record.setdefault("images", {})[name] = relative
        pair_rows.append(record)
        candidates.append(PairCandidates(index, episode, alfred_split, record["scene"], obj, rec,
                                         tuple((i["repeat_idx"], i["text"]) for i in record["instructions"]),
                                         *ious["target"], *ious["destination"]))
    for name, parts in arrays.items():
        write_npy_atomic(out / "regions" / f"{name}.npy", np.concatenate(parts).astype(parts[0].dtype))
    write_jsonl_atomic(out / "pairs.jsonl", pair_rows)
    recipe = {"split": {"sizes": dict(SIZES), "group_by": "episode"}, "samples": {"positive_iou": 0.7,
                                                                                 "negative_iou": 0.3}}
    result = make_splits(candidates, SplitConfig.from_recipe(recipe["split"]),
                         SampleConfig.from_recipe(recipe["samples"]), seed)
    for split, samples in result.samples.items():
        write_jsonl_atomic(out / "samples" / f"{split}.jsonl", (asdict(s) for s in samples))
    write_jsonl_atomic(out / "rejects.jsonl", [])
    manifest = {"name": "alfred-fc-test", "version": "1", "format_version": 1, "created_by": "tests", "recipe": recipe,
                "seed": seed, "source": {"root": "synthetic", "fingerprint": "none"},
                "detector": {"feature_dtype": "float32"}, "counts": result.counts, "shortfalls": result.shortfalls}
    write_json_atomic(out / "manifest.json", dict(manifest, files=file_checksums(out)))
    return out


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return write_contract_dataset(tmp_path_factory.mktemp("out") / "OUT")


def corrupted(source: Path, target: Path) -> Path:
    shutil.copytree(source, target)
    return target


def validate(out: Path, capsys) -> tuple[int, str]:
    code = main(["validate", str(out)])
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def test_clean_output_gives_exit_0_and_one_line(dataset, capsys):
    code, text = validate(dataset, capsys)
    assert code == 0, text
    assert len(text.strip().splitlines()) == 1 and "valid" in text


def test_edited_label_is_named(dataset, tmp_path, capsys):
    out = corrupted(dataset, tmp_path / "OUT")
    path = out / "samples" / "train.jsonl"
    rows = read_jsonl(path)
    line = next(k for k, r in enumerate(rows) if r["negative_kind"] == "none")
    rows[line]["y_targ"] = 0
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    code, text = validate(out, capsys)
    assert code == 1
    assert "samples/train.jsonl: sha256 differs" in text
    assert f"samples/train.jsonl:{line + 1}: labels y_targ=0" in text


def test_truncated_feature_file_is_named(dataset, tmp_path, capsys):
    out = corrupted(dataset, tmp_path / "OUT")
    path = out / "regions" / "features.npy"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    code, text = validate(out, capsys)
    assert code == 1
    assert "regions/features.npy: sha256 differs" in text
    assert "regions/features.npy: cannot be read as .npy" in text


def test_changed_image_and_unlisted_file_are_named(dataset, tmp_path, capsys):
    out = corrupted(dataset, tmp_path / "OUT")
    image = out / "images" / "000003-destination.png"
    image.write_bytes(image.read_bytes() + b"\0")
    (out / "notes.txt").write_text("stray")
    code, text = validate(out, capsys)
    assert code == 1
    assert "images/000003-destination.png: sha256 differs" in text
    assert "notes.txt: present but not listed" in text


def _rewrite_with_checksums(out: Path) -> None:
    """Re-sign the manifest so only the semantic checks can catch what was planted."""
    manifest = json.loads((out / "manifest.json").read_text())
    write_json_atomic(out / "manifest.json", dict(manifest, files=file_checksums(out)))


def test_semantic_corruptions_are_each_named(dataset, tmp_path, capsys):
    out = corrupted(dataset, tmp_path / "OUT")
    train, test = read_jsonl(out / "samples" / "train.jsonl"), read_jsonl(out / "samples" / "test.jsonl")
    test.append(dict(train[0], split="test"))  # an episode in two splits, from ALFRED train, and unbalanced
    write_jsonl_atomic(out / "samples" / "test.jsonl", test)
    train[1]["target_iou"] = 0.95  # disagrees with regions/iou.npy
    train[2]["target_region"] = 10_000  # out of the pair's rows
    del train[3]["negative_kind"]  # schema
    write_jsonl_atomic(out / "samples" / "train.jsonl", train)
    features = np.load(out / "regions" / "features.npy")
    features[5, 7] = np.nan
    write_npy_atomic(out / "regions" / "features.npy", features)
    _rewrite_with_checksums(out)
    code, text = validate(out, capsys)
    assert code == 1
    episode = train[0]["episode"]
    for expected in (f"episode {episode} is also in train", f"episode {episode} comes from ALFRED train",
                     "samples/test.jsonl: ", "not 1 negatives per positive",
                     "samples/train.jsonl:2: target_iou 0.95", "samples/train.jsonl:3: target_region 10000",
                     "samples/train.jsonl:4: missing field 'negative_kind'",
                     "regions/features.npy: holds NaN", "counts['test']['samples']"):
        assert expected in text, expected
    assert "sha256" not in text


def test_missing_manifest_is_an_error(tmp_path, capsys):
    code, text = validate(tmp_path, capsys)
    assert code == 1 and "no manifest" in text
