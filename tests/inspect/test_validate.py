"""``alfredfc validate``: clean on a fresh build, and names every corruption planted in a copy of it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from alfredfc.cli import main
from alfredfc.dataset.format import signed_files
from alfredfc.dataset.io import file_checksums, read_jsonl, write_json_atomic, write_jsonl_atomic, write_npy_atomic


def corrupted(source: Path, target: Path) -> Path:
    shutil.copytree(source, target)
    return target


def validate(out: Path, capsys) -> tuple[int, str]:
    code = main(["validate", str(out)])
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def test_clean_output_gives_exit_0_and_one_line(built_dataset, capsys):
    code, text = validate(built_dataset, capsys)
    assert code == 0, text
    assert len(text.strip().splitlines()) == 1 and "valid" in text


def test_edited_label_is_named(built_dataset, tmp_path, capsys):
    out = corrupted(built_dataset, tmp_path / "OUT")
    path = out / "samples" / "train.jsonl"
    rows = read_jsonl(path)
    line = next(k for k, r in enumerate(rows) if r["negative_kind"] == "none")
    rows[line]["y_targ"] = 0
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    code, text = validate(out, capsys)
    assert code == 1
    assert "samples/train.jsonl: sha256 differs" in text
    assert f"samples/train.jsonl:{line + 1}: labels y_targ=0" in text


def test_swapped_instruction_labels_follow_the_types(built_dataset, tmp_path, capsys):
    """A swapped instruction of another object type cannot keep y_targ = 1; validate names the line and the types."""
    out = corrupted(built_dataset, tmp_path / "OUT")
    pairs = {p["episode"]: p for p in read_jsonl(out / "pairs.jsonl")}
    path = out / "samples" / "train.jsonl"
    rows = read_jsonl(path)
    line = next(
        k
        for k, r in enumerate(rows)
        if r["negative_kind"] == "instruction"
        and pairs[r["episode"]]["object_type"] != pairs[r["instruction_episode"]]["object_type"]
    )
    assert rows[line]["y_targ"] == 0  # as built
    rows[line]["y_targ"] = 1
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    code, text = validate(out, capsys)
    assert code == 1 and f"samples/train.jsonl:{line + 1}: labels y_targ=1" in text
    assert f"types ('{pairs[rows[line]['episode']]['object_type']}'" in text


def test_region_negative_with_a_true_destination_is_named(built_dataset, tmp_path, capsys):
    """A default build's rule: a region negative's destination candidate is a clear miss too."""
    from alfredfc.stages.samples import sample_id

    out = corrupted(built_dataset, tmp_path / "OUT")
    pairs = {p["episode"]: p for p in read_jsonl(out / "pairs.jsonl")}
    iou = np.load(out / "regions" / "iou.npy")
    path = out / "samples" / "train.jsonl"
    rows = read_jsonl(path)
    line = next(k for k, r in enumerate(rows) if r["negative_kind"] == "region")
    row = rows[line]
    start, stop = pairs[row["episode"]]["destination_regions"]
    true_row = start + int(np.argmax(iou[start:stop]))
    row.update(destination_region=true_row, destination_iou=round(float(iou[true_row]), 6), y_dest=1)
    row["sample_id"] = sample_id(
        row["episode"],
        row["repeat_idx"],
        row["instruction_episode"],
        row["target_region"],
        true_row,
        row["negative_kind"],
    )
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    code, text = validate(out, capsys)
    assert code == 1
    assert (
        f"samples/train.jsonl:{line + 1}: a 'region' sample whose IoUs give region labels (0, 1) "
        f"(samples.region_negative = 'both-candidates')"
    ) in text


def test_a_build_validates_by_the_rules_its_manifest_records(built_dataset, tmp_path, capsys):
    """The same samples read under an older build's recorded rule (one clear miss, on the target side) are wrong
    there: validate takes the rule from the manifest, not from today's defaults."""
    out = corrupted(built_dataset, tmp_path / "OUT")
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["recipe"]["samples"]["region_negative"] = "target"
    write_json_atomic(out / "manifest.json", manifest)
    code, text = validate(out, capsys)
    assert code == 1 and "region labels (0, 0) (samples.region_negative = 'target')" in text


def test_truncated_feature_file_is_named(built_dataset, tmp_path, capsys):
    out = corrupted(built_dataset, tmp_path / "OUT")
    path = out / "regions" / "features.npy"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    code, text = validate(out, capsys)
    assert code == 1
    assert "regions/features.npy: sha256 differs" in text
    assert "regions/features.npy: cannot be read as .npy" in text


def test_changed_image_and_unlisted_file_are_named(built_dataset, tmp_path, capsys):
    out = corrupted(built_dataset, tmp_path / "OUT")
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
    write_json_atomic(out / "manifest.json", dict(manifest, files=file_checksums(out, signed_files(out))))


def test_semantic_corruptions_are_each_named(built_dataset, tmp_path, capsys):
    out = corrupted(built_dataset, tmp_path / "OUT")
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
    for expected in (
        f"episode {episode} is also in train",
        f"episode {episode} comes from ALFRED train",
        "samples/test.jsonl: ",
        "not 1 negatives per positive",
        "samples/train.jsonl:2: target_iou 0.95",
        "samples/train.jsonl:3: target_region 10000",
        "samples/train.jsonl:4: missing field 'negative_kind'",
        "regions/features.npy: holds NaN",
        "counts['test']['samples']",
    ):
        assert expected in text, expected
    assert "sha256" not in text


def test_missing_manifest_is_an_error(tmp_path, capsys):
    code, text = validate(tmp_path, capsys)
    assert code == 1 and "no manifest" in text


def test_the_manifest_records_the_build_environment(built_dataset):
    import platform

    import torch
    import torchvision

    environment = json.loads((built_dataset / "manifest.json").read_text())["environment"]
    assert environment["python"] == platform.python_version()
    for package, module in (("torch", torch), ("torchvision", torchvision)):  # metadata has no local "+cu..." tag
        assert environment["packages"][package].split("+")[0] == module.__version__.split("+")[0]
    assert set(environment["packages"]) >= {"opencv-python-headless", "numpy", "pillow", "pycocotools", "tokenizers"}
    assert all(environment["packages"].values())
    assert environment["device"] == "cpu" and environment["gpu"] is None and environment["cpu"]
    assert environment["torch_threads"] == 2


def test_other_installed_versions_are_a_note_not_a_problem(built_dataset, tmp_path, capsys):
    out = corrupted(built_dataset, tmp_path / "out")
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["environment"]["packages"]["numpy"] = "0.0.1"
    write_json_atomic(out / "manifest.json", manifest)
    code, text = validate(out, capsys)
    assert code == 0, text
    assert "note: numpy: built with 0.0.1, installed " in text and "valid" in text
    del manifest["environment"]
    write_json_atomic(out / "manifest.json", manifest)
    code, text = validate(out, capsys)
    assert code == 0 and "records no build environment" in text


def test_a_task_folder_in_train_and_val_is_named():
    """Grouped by task folder (the default), two trials of one folder on both sides of train/val are a problem; a
    build recorded as grouped by episode (the earlier default) allows it."""
    from alfredfc.inspect.validate import check_splits
    from alfredfc.recipe.build import SampleConfig

    folder = "train/pick_and_place_simple-Mug-None-Desk-301"
    pairs = [{"episode": f"{folder}/trial_{k}", "scene": 301, "alfred_split": "train"} for k in range(2)]
    samples = {
        "train": [{"episode": pairs[0]["episode"], "instruction_episode": pairs[0]["episode"], "y": 1}],
        "val": [{"episode": pairs[1]["episode"], "instruction_episode": pairs[1]["episode"], "y": 1}],
        "test": [],
    }
    config = SampleConfig(balance_ratio=1.0)
    for group_by, named in (("task", True), ("episode", False)):
        manifest = {"recipe": {"split": {"group_by": group_by}}, "counts": {}}
        problems = check_splits(pairs, samples, manifest, config)
        assert (f"samples/val.jsonl: task folder {folder} is also in train" in problems) == named, problems


def _plant_referents(out: Path, kind: str, referents) -> tuple[int, dict]:
    """The first train sample of ``kind`` and its pair, the pair's line given ``referent_boxes =
    referents(the box of the sample's target region)``, the manifest re-signed: (line, sample)."""
    pairs = read_jsonl(out / "pairs.jsonl")
    boxes = np.load(out / "regions" / "boxes.npy")
    rows = read_jsonl(out / "samples" / "train.jsonl")
    line = next(k for k, r in enumerate(rows) if r["negative_kind"] == kind)
    row = rows[line]
    pair = next(p for p in pairs if p["target_regions"][0] <= row["target_region"] < p["target_regions"][1])
    pair["referent_boxes"] = referents([float(v) for v in boxes[row["target_region"]]])
    write_jsonl_atomic(out / "pairs.jsonl", pairs)
    _rewrite_with_checksums(out)
    return line + 1, row


def _narrowed(box: list[float]) -> list[float]:
    """``box`` cut to its left 60%: IoU 0.6 with it."""
    return [box[0], box[1], box[0] + 0.6 * (box[2] - box[0]), box[3]]


# (negative kind, the referent boxes planted from the sample's target region's box, what validate must say); None:
# a referent that overlaps the clear miss at IoU 0.216 <= negative_iou, which breaks nothing
PICK_TWO_BREAKS = [
    ("region", lambda box: [box], "referent_boxes at IoU 1.000 > samples.negative_iou 0.3"),
    ("both", lambda box: [[0.0, 0.0, 1.0, 1.0], _narrowed(box)], "referent_boxes at IoU 0.600 > samples.negative_iou"),
    ("region", lambda box: [_narrowed(_narrowed(_narrowed(box)))], None),
    ("both", lambda box: [box[:3]], "is not a list of boxes in the frame"),
    ("region", lambda box: [[box[2], box[1], box[0], box[3]]], "is not a list of boxes in the frame"),
]


@pytest.mark.parametrize(("kind", "referents", "message"), PICK_TWO_BREAKS)
def test_a_broken_pick_two_rule_is_named(built_dataset, tmp_path, capsys, kind, referents, message):
    """A clear miss of the target on the target type's other object ("two X" names it too) breaks the pick-two
    rule; the copy is re-signed, so only the content check can see it."""
    out = corrupted(built_dataset, tmp_path / "OUT")
    line, row = _plant_referents(out, kind, referents)
    code, text = validate(out, capsys)
    if message is None:
        assert code == 0, text
        return
    assert code == 1 and message in text, text
    if "referent_boxes at IoU" in message:
        where = f"samples/train.jsonl:{line}: target_region {row['target_region']} "
        assert f"{where}(IoU {row['target_iou']:.3f}) is a clear miss of the target in a {kind!r} sample" in text


@pytest.mark.parametrize("split", ["train", "test"])
def test_a_positive_beyond_the_cap_per_instruction_is_named(built_dataset, tmp_path, capsys, split):
    out = corrupted(built_dataset, tmp_path / "OUT")
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["recipe"]["samples"]["max_positives_per_instruction"] = 1
    write_json_atomic(out / "manifest.json", manifest)
    rows = read_jsonl(out / "samples" / f"{split}.jsonl")
    rows.append(next(r for r in rows if r["negative_kind"] == "none"))
    write_jsonl_atomic(out / "samples" / f"{split}.jsonl", rows)
    _rewrite_with_checksums(out)
    code, text = validate(out, capsys)
    assert code == 1
    assert f"samples/{split}.jsonl:{len(rows)}: a positive beyond samples.max_positives_per_instruction = 1" in text


def _lines(out: Path, relative: str, change) -> None:
    """``relative``'s lines, ``change(rows)`` in place, written back."""
    rows = read_jsonl(out / relative)
    change(rows)
    write_jsonl_atomic(out / relative, rows)


def _array(out: Path, name: str, change) -> None:
    """``regions/<name>.npy``, ``change(array, pairs)`` in place, written back."""
    array = np.load(out / "regions" / f"{name}.npy")
    change(array, read_jsonl(out / "pairs.jsonl"))
    write_npy_atomic(out / "regions" / f"{name}.npy", array)


def _of_kind(rows: list[dict], kind: str) -> dict:
    return next(r for r in rows if r["negative_kind"] == kind)


def _partner_of_the_same_object_type(out: Path) -> None:
    """An 'instruction' sample's instruction swapped for one of an episode of the same object type, which
    samples.instruction_partners = 'disjoint-types' forbids."""
    pairs = read_jsonl(out / "pairs.jsonl")
    by_episode = {p["episode"]: p for p in pairs}

    def change(rows):
        for row in rows:
            image = by_episode[row["episode"]]
            same = [p for p in pairs if p["object_type"] == image["object_type"] and p["episode"] != row["episode"]]
            if row["negative_kind"] == "instruction" and same:
                row.update(instruction_episode=same[0]["episode"], repeat_idx=0)
                row["instruction"] = same[0]["instructions"][0]["text"]
                return
        raise AssertionError("no instruction sample whose object type has another episode")

    _lines(out, "samples/train.jsonl", change)


def _a_later_score_higher(array, pairs):
    start = next(p["target_regions"][0] for p in pairs if p["target_regions"][1] - p["target_regions"][0] >= 2)
    array[start + 1] = array[start] + 1.0


# (the rule, an edit of a copy that breaks it, what validate must say): the copy is re-signed, so only the content
# check can see it; the rules checked elsewhere (labels, region sides, splits, counts, IoUs, pick two) are above
RULES = [
    ("partners", _partner_of_the_same_object_type, "not allowed onto"),
    (
        "own instruction",
        lambda out: _lines(
            out,
            "samples/train.jsonl",
            lambda rows: _of_kind(rows, "instruction").update(
                instruction_episode=_of_kind(rows, "instruction")["episode"]
            ),
        ),
        "a 'instruction' sample with instruction_episode",
    ),
    (
        "kind",
        lambda out: _lines(out, "samples/train.jsonl", lambda rows: rows[0].update(negative_kind="odd")),
        "negative_kind 'odd' is not one of",
    ),
    (
        "text",
        lambda out: _lines(out, "samples/val.jsonl", lambda rows: rows[0].update(instruction="Go.")),
        "samples/val.jsonl:1: instruction is not repeat_idx",
    ),
    (
        "id",
        lambda out: _lines(out, "samples/test.jsonl", lambda rows: rows[0].update(sample_id="0" * 16)),
        "samples/test.jsonl:1: sample_id 0000000000000000 does not match its content",
    ),
    (
        "unique",
        lambda out: _lines(out, "samples/train.jsonl", lambda rows: rows.append(dict(rows[0]))),
        "occurs more than once",
    ),
    (
        "triple",
        lambda out: _lines(out, "samples/train.jsonl", lambda rows: rows.append(dict(rows[0]))),
        "the same (instruction, target, destination) as an earlier sample",
    ),
    (
        "rows",
        lambda out: _lines(
            out, "samples/train.jsonl", lambda rows: rows[0].update(target_region=rows[0]["destination_region"])
        ),
        "is outside the pair's target rows",
    ),
    (
        "scores",
        lambda out: _array(out, "scores", _a_later_score_higher),
        "target regions are not in descending score order",
    ),
    (
        "frame",
        lambda out: _array(out, "frame", lambda a, pairs: a.__setitem__(pairs[0]["target_regions"][0], 1)),
        "pairs.jsonl:1: regions/frame.npy rows",
    ),
    (
        "frame value",
        lambda out: _array(out, "frame", lambda a, pairs: a.__setitem__(0, 2)),
        "regions/frame.npy: values other than 0 (target) and 1",
    ),
    (
        "iou range",
        lambda out: _array(out, "iou", lambda a, pairs: a.__setitem__(0, 1.5)),
        "regions/iou.npy: IoU outside [0, 1]",
    ),
    (
        "pair order",
        lambda out: _lines(out, "pairs.jsonl", lambda rows: rows[0].update(pair_index=5)),
        "pairs.jsonl:1: pair_index 5, expected 0",
    ),
    (
        "one pair per placement",
        lambda out: _lines(out, "pairs.jsonl", lambda rows: rows[1].update(episode=rows[0]["episode"])),
        "placement 0 has 2 pairs",
    ),
    (
        "tiling",
        lambda out: _lines(
            out,
            "pairs.jsonl",
            lambda rows: rows[-1].update(
                destination_regions=[rows[-1]["destination_regions"][0], rows[-1]["destination_regions"][1] - 1]
            ),
        ),
        "region ranges overlap or leave rows of regions/",
    ),
    (
        "uncertain flag",
        lambda out: _lines(out, "pairs.jsonl", lambda rows: rows[0].update(mask_uncertain=True)),
        "pairs.jsonl:1: mask_uncertain True disagrees with mask_confidence 1.0",
    ),
    (
        "uncertain kept",
        lambda out: _lines(
            out,
            "pairs.jsonl",
            lambda rows: rows[0].update(mask_method="estimated", mask_confidence=0.5, mask_uncertain=True),
        ),
        "pairs.jsonl:1: an uncertain mask (confidence 0.5) kept while mask.uncertain is 'reject'",
    ),
    (
        "mask source",
        lambda out: _lines(
            out, "pairs.jsonl", lambda rows: rows[0].update(mask_method="detected", mask_confidence=0.9)
        ),
        "pairs.jsonl:1: mask_method 'detected' in a build whose recipe has mask.source 'estimate'",
    ),
]


@pytest.mark.parametrize(("rule", "edit", "message"), RULES, ids=[rule for rule, _, _ in RULES])
def test_each_rule_the_build_enforces_is_checked(built_dataset, tmp_path, capsys, rule, edit, message):
    out = corrupted(built_dataset, tmp_path / "OUT")
    edit(out)
    _rewrite_with_checksums(out)
    code, text = validate(out, capsys)
    assert code == 1 and message in text, text
