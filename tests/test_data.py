"""The Dataset loader on a tiny dataset written here in the exact output format of README.md."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from alfredfc.dataset.format import REGIONS
from alfredfc.dataset.loader import FetchCarryDataset, collate, split_instructions
from alfredfc.errors import DatasetError
from alfredfc.model import Text

OBJECTS = ["apple", "mug", "book", "pencil", "soap", "kettle"]
RECEPTACLES = ["table", "shelf", "sink", "drawer", "sofa"]
TEMPLATES = ["put the {o} on the {r}", "move a {o} to the {r}", "take the {o} and place it in the {r}"]


def write_jsonl(path: Path, records) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r) + "\n" for r in records), encoding="utf-8")


def write_tiny_dataset(root: Path, seed: int, pairs=(40, 12, 12), regions_per_frame=6, feature_dim=1024,
                       noise=0.6) -> Path:
    """A dataset in the README's output format with a planted signal: a region's feature is its class's prototype
    plus noise, and the instruction names the target's and the destination's classes."""
    rng = np.random.default_rng(seed)
    classes = OBJECTS + RECEPTACLES
    prototypes = rng.normal(size=(len(classes), feature_dim)).astype(np.float32)
    arrays = {name: [] for name in REGIONS}
    pair_records, samples, row = [], {"train": [], "val": [], "test": []}, 0
    split_of = ["train"] * pairs[0] + ["val"] * pairs[1] + ["test"] * pairs[2]
    for index, split in enumerate(split_of):
        obj, rec = rng.choice(len(OBJECTS)), len(OBJECTS) + rng.choice(len(RECEPTACLES))
        episode = f"{'train' if split != 'test' else 'valid_seen'}/pick_and_place_simple-{index}/trial_{index}"
        ranges, truth_rows = [], []
        for frame, truth in enumerate((obj, rec)):
            others = [c for c in range(len(classes)) if c != truth]
            frame_classes = [truth] + list(rng.choice(others, regions_per_frame - 1, replace=False))
            order = rng.permutation(regions_per_frame)
            truth_rows.append(row + int(np.argwhere(order == 0)[0, 0]))
            for rank, position in enumerate(order):
                x1, y1 = rng.uniform(0, 200, 2)
                x2, y2 = x1 + rng.uniform(20, 100), y1 + rng.uniform(20, 100)
                w, h = x2 - x1, y2 - y1
                cls = frame_classes[position]
                arrays["features"].append(prototypes[cls] + noise * rng.normal(size=feature_dim))
                arrays["boxes"].append([x1, y1, x2, y2])
                arrays["geometry"].append([x1 / 300, y1 / 300, x2 / 300, y2 / 300, w / 300, h / 300, w * h / 9e4])
                arrays["scores"].append(1.0 - rank / regions_per_frame)
                arrays["classes"].append(cls)
                arrays["pair_index"].append(index)
                arrays["frame"].append(frame)
                arrays["iou"].append(0.9 if position == 0 else 0.1)
            ranges.append([row, row + regions_per_frame])
            row += regions_per_frame
        texts = [t.format(o=OBJECTS[obj], r=classes[rec]) for t in rng.permutation(TEMPLATES)[:2]]
        pair_records.append({
            "pair_index": index, "episode": episode, "alfred_split": episode.split("/")[0], "scene": 1,
            "object_type": OBJECTS[obj], "receptacle_type": classes[rec],
            "target_image": "000000001.jpg", "destination_image": "000000009.jpg",
            "target_box": arrays["boxes"][truth_rows[0]], "destination_box": arrays["boxes"][truth_rows[1]],
            "mask_method": "ground_truth", "mask_confidence": 1.0,
            "mask_uncertain": False, "target_regions": ranges[0], "destination_regions": ranges[1],
            "instructions": [{"repeat_idx": i, "text": t} for i, t in enumerate(texts)],
            "images": {"target": f"images/{index:06d}-target.jpg", "destination": f"images/{index:06d}-destination.png"},
            "_truth_rows": truth_rows, "_classes": (int(obj), int(rec)),
        })
    for pair in pair_records:
        split = split_of[pair["pair_index"]]
        same_split = [p for p in pair_records if split_of[p["pair_index"]] == split and
                      p["_classes"][0] != pair["_classes"][0] and p["_classes"][1] != pair["_classes"][1]]
        for repeat, instruction in enumerate(pair["instructions"]):
            start = pair["target_regions"][0]
            base = {"split": split, "episode": pair["episode"], "repeat_idx": repeat}
            truth_t, truth_d = pair["_truth_rows"]
            kind = ["region", "instruction", "both"][rng.integers(3)]
            cand_t, cand_d, text, text_episode = truth_t, truth_d, instruction["text"], pair["episode"]
            if kind in ("region", "both"):
                if kind == "both" or rng.random() < 0.5:
                    cand_t = start + int(rng.choice([r for r in range(regions_per_frame) if start + r != truth_t]))
                else:
                    d0 = pair["destination_regions"][0]
                    cand_d = d0 + int(rng.choice([r for r in range(regions_per_frame) if d0 + r != truth_d]))
            if kind in ("instruction", "both"):
                pool = same_split or [p for p in pair_records if p["_classes"] != pair["_classes"]]
                other = pool[rng.integers(len(pool))]
                text, text_episode = other["instructions"][0]["text"], other["episode"]
            for label, (t, d, txt, txt_ep, k) in enumerate([(cand_t, cand_d, text, text_episode, kind),
                                                           (truth_t, truth_d, instruction["text"], pair["episode"],
                                                            "none")][::-1]):
                y_targ = int(t == truth_t and txt_ep == pair["episode"])
                y_dest = int(d == truth_d and txt_ep == pair["episode"])
                samples[split].append({
                    **base, "sample_id": f"{split}-{len(samples[split]):06d}", "instruction": txt,
                    "instruction_episode": txt_ep, "target_region": t, "destination_region": d,
                    "target_iou": arrays["iou"][t], "destination_iou": arrays["iou"][d],
                    "y_targ": y_targ, "y_dest": y_dest, "y": y_targ & y_dest, "negative_kind": k,
                })
    (root / "regions").mkdir(parents=True, exist_ok=True)
    for name, values in arrays.items():
        np.save(root / REGIONS[name].file, np.asarray(values, dtype=REGIONS[name].dtype_of("float32")))
    write_jsonl(root / "pairs.jsonl", [{k: v for k, v in p.items() if not k.startswith("_")} for p in pair_records])
    for split, records in samples.items():
        write_jsonl(root / "samples" / f"{split}.jsonl", records)
    files = {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
             for p in sorted(root.rglob("*")) if p.is_file()}
    manifest = {"name": "tiny-alfred-fc", "version": "0", "format_version": 2, "created_by": "tests/test_data.py",
                "recipe": {}, "seed": seed, "source": {"root": "synthetic", "fingerprint": str(seed)},
                "detector": {"features_dtype": "float32"}, "counts": {s: len(r) for s, r in samples.items()},
                "shortfalls": {}, "files": files}
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1), encoding="utf-8")
    return root


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny"), seed=0)


def test_items_carry_candidates_context_and_labels(tiny):
    dataset = FetchCarryDataset(tiny, "train", context_regions=4)
    features = np.load(tiny / "regions" / "features.npy")
    sample = json.loads((tiny / "samples" / "train.jsonl").read_text().splitlines()[1])
    item = dataset[1]
    assert item.sample_id == sample["sample_id"] and item.instruction == sample["instruction"]
    assert np.array_equal(item.target.features[0], features[sample["target_region"]])
    assert np.array_equal(item.destination.features[0], features[sample["destination_region"]])
    pair = next(json.loads(l) for l in (tiny / "pairs.jsonl").read_text().splitlines()
                if json.loads(l)["episode"] == sample["episode"])
    start = pair["destination_regions"][0]
    assert np.array_equal(item.destination_context.features, features[start : start + 4])
    assert item.target_context.mask.all() and (item.y_targ, item.y_dest, item.y) == (
        sample["y_targ"], sample["y_dest"], sample["y"])
    assert isinstance(dataset.arrays["features"], np.memmap)


def test_context_is_padded_when_the_frame_has_fewer_regions(tiny):
    item = FetchCarryDataset(tiny, "val", context_regions=9)[0]
    assert item.target_context.mask.tolist() == [True] * 6 + [False] * 3
    assert not item.target_context.features[6:].any()


def test_collate_batches_and_pads_text(tiny):
    dataset = FetchCarryDataset(tiny, "test", context_regions=4)

    def tokenize(texts):
        lengths = [len(t.split()) for t in texts]
        ids = torch.zeros(len(texts), max(lengths), dtype=torch.long)
        mask = torch.arange(max(lengths))[None] < torch.tensor(lengths)[:, None]
        return Text(ids.masked_fill(mask, 5), mask)

    batch = collate([dataset[i] for i in range(3)], tokenize)
    assert batch.target.features.shape == (3, 1, 1024) and batch.target_context.mask.shape == (3, 4)
    assert batch.y.dtype == torch.long and batch.text.mask.shape[0] == 3
    assert batch.text.mask.sum(1).tolist() == [len(dataset[i].instruction.split()) for i in range(3)]
    assert split_instructions(tiny, "test") == [s["instruction"] for s in dataset.samples]


def test_bad_input_names_the_file(tmp_path):
    root = write_tiny_dataset(tmp_path / "bad", seed=1, pairs=(4, 2, 2))
    lines = (root / "samples" / "train.jsonl").read_text().splitlines()
    broken = json.loads(lines[0])
    broken["target_region"] = 10_000
    (root / "samples" / "train.jsonl").write_text("\n".join([json.dumps(broken)] + lines[1:]) + "\n")
    with pytest.raises(DatasetError, match=r"train\.jsonl:1: target_region 10000"):
        FetchCarryDataset(root, "train", context_regions=4)
    (root / "samples" / "val.jsonl").write_text("{not json\n")
    with pytest.raises(DatasetError, match=r"val\.jsonl:1: not valid JSON"):
        FetchCarryDataset(root, "val", context_regions=4)
    (root / "regions" / "geometry.npy").unlink()
    with pytest.raises(DatasetError, match="geometry.npy: file not found"):
        FetchCarryDataset(root, "test", context_regions=4)
