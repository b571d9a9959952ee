"""`alfredfc export` end to end: the real `datasets` and pandas read the export row for row equal to the build,
the card declares it, `alfredfc train` on the export sees the build's batches, `alfredfc validate` checks it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

datasets = pytest.importorskip("datasets")
pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from alfredfc.cli import main
from alfredfc.dataset.format import (
    FEATURE_DIM,
    FRAMES,
    REGIONS,
    SAMPLE_FIELDS,
    SPLITS,
    load_region_array,
    read_manifest,
    signed_files,
)
from alfredfc.dataset.io import read_jsonl
from alfredfc.dataset.loader import FetchCarryDataset
from alfredfc.errors import DatasetError
from alfredfc.export.reader import ExportDataset
from alfredfc.export.schema import (
    CONTEXT_FIELDS,
    context_column,
    export_features,
    image_column,
    region_column,
)
from alfredfc.model.tokenizer import TRAIN_SPLIT_VOCAB, load_tokenizer
from alfredfc.training.data import collate, open_split
from alfredfc.training.predict import make_tokenize
from alfredfc.training.runs import prepare_vocabulary
from alfredfc.training.trainer import batch_indices

K = 16
SHARD_ROWS = 25  # the fixture's 60 train rows go to 3 files


@pytest.fixture(scope="module")
def exported(built_dataset, tmp_path_factory) -> Path:
    to = tmp_path_factory.mktemp("export") / "hub"
    assert (
        main(
            [
                "export",
                str(built_dataset),
                "--to",
                str(to),
                "--context-regions",
                str(K),
                "--shard-rows",
                str(SHARD_ROWS),
                "--row-group-rows",
                "8",
                "--no-progress",
            ]
        )
        == 0
    )
    return to


def data_files(root: Path) -> dict[str, list[str]]:
    return {split: sorted(str(p) for p in (root / "data").glob(f"{split}-*.parquet")) for split in SPLITS}


def test_export_layout_is_sharded_and_listed(exported, built_dataset):
    files = data_files(exported)
    assert [len(files[split]) for split in SPLITS] == [3, 1, 1]
    assert Path(files["train"][0]).name == "train-00000-of-00003.parquet"
    meta = json.loads((exported / "export.json").read_text())
    assert meta["context_regions"] == K and meta["build"]["source"] == read_manifest(built_dataset)["source"]
    assert sorted(meta["files"]) == sorted(
        ["LICENSE", "README.md", *(Path(f).relative_to(exported).as_posix() for split in SPLITS for f in files[split])]
    )
    assert all(pq.ParquetFile(f).metadata.num_row_groups == 4 for f in files["train"][:2])  # 25 rows, groups of 8


def assert_rows_equal_build(rows, build: Path, split: str, features_dtype: str | None):
    """Every field of every row against the sample lines, regions/ arrays, images and FetchCarryDataset; with
    ``features_dtype`` None the values only (datasets' numpy format gives float16 columns as float32)."""
    samples = read_jsonl(build / "samples" / f"{split}.jsonl")
    pairs = {p["episode"]: p for p in read_jsonl(build / "pairs.jsonl")}
    loader = FetchCarryDataset(build, split, K)
    arrays = {name: load_region_array(build, name) for name in REGIONS}
    assert len(rows) == len(samples) == len(loader) > 0
    for index, (row, sample) in enumerate(zip(rows, samples)):
        assert {name: row[name] for name in SAMPLE_FIELDS} == sample
        item = loader[index]
        for frame in FRAMES:
            for name in REGIONS:
                value, expected = np.asarray(row[region_column(frame, name)]), arrays[name][sample[f"{frame}_region"]]
                assert np.array_equal(value, expected), (index, frame, name)
                assert features_dtype is None or value.dtype == expected.dtype, (index, frame, name)
            if features_dtype is not None:
                assert np.asarray(row[region_column(frame, "features")]).dtype == np.dtype(features_dtype)
            context = getattr(item, f"{frame}_context")
            for name in CONTEXT_FIELDS:
                assert np.array_equal(np.asarray(row[context_column(frame, name)]), getattr(context, name))
            image = row[image_column(frame)]
            assert image["bytes"] == (build / pairs[sample["episode"]]["images"][frame]).read_bytes()


@pytest.mark.slow
def test_datasets_loads_every_row_equal_to_the_build(exported, built_dataset, tmp_path):
    manifest = read_manifest(built_dataset)
    loaded = datasets.load_dataset("parquet", data_files=data_files(exported), cache_dir=str(tmp_path / "cache"))
    assert loaded["train"].features == export_features(manifest["features_dtype"], K)
    for split in SPLITS:
        raw = (
            loaded[split]
            .cast_column("target_image", datasets.Image(decode=False))
            .cast_column("destination_image", datasets.Image(decode=False))
            .with_format("numpy")
        )
        assert_rows_equal_build([raw[i] for i in range(len(raw))], built_dataset, split, manifest["features_dtype"])
    image = loaded["test"][0]["destination_image"]  # decoded by datasets into a PIL image
    assert image.size == (300, 300)


def test_load_dataset_on_the_folder_reads_the_card(exported, built_dataset, tmp_path):
    dtype = read_manifest(built_dataset)["features_dtype"]
    loaded = datasets.load_dataset(str(exported), cache_dir=str(tmp_path / "cache"))
    counts = json.loads((exported / "export.json").read_text())["build"]["counts"]
    assert {split: loaded[split].num_rows for split in SPLITS} == {s: counts[s]["samples"] for s in SPLITS}
    assert loaded["val"].features["target_context_features"] == datasets.List(
        datasets.List(datasets.Value(dtype), length=FEATURE_DIM), length=K
    )


def test_pandas_reads_the_same_files(exported, built_dataset):
    manifest = read_manifest(built_dataset)
    for split in SPLITS:
        assert_rows_equal_build(
            pandas_rows(data_files(exported)[split]), built_dataset, split, manifest["features_dtype"]
        )


def pandas_rows(files: list[str]) -> list[dict]:
    import pandas as pd

    frame = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    columns = {name: frame[name].to_numpy() for name in frame.columns}  # numpy scalars keep their dtype
    rows = [{name: values[i] for name, values in columns.items()} for i in range(len(frame))]
    for row in rows:  # nested lists arrive as object arrays of arrays
        for name, value in row.items():
            if isinstance(value, np.ndarray) and value.dtype == object:
                row[name] = np.stack(value)
    return rows


def test_card_declares_the_build(exported, built_dataset):
    manifest = read_manifest(built_dataset)
    text = (exported / "README.md").read_text()
    header = yaml.safe_load(text.split("---\n")[1])
    assert header["license"] == "mit" and header["source_datasets"] == ["extended|alfred"]
    assert header["size_categories"] == ["n<1K"]
    assert {s["name"]: s["num_examples"] for s in header["dataset_info"]["splits"]} == {
        split: manifest["counts"][split]["samples"] for split in SPLITS
    }
    assert header["configs"][0]["data_files"][0] == {"split": "train", "path": "data/train-*.parquet"}
    assert [f["name"] for f in header["dataset_info"]["features"]] == list(export_features("float32", K))
    counts = manifest["counts"]["train"]
    assert f"| train | {counts['samples']} | {counts['episodes']} |" in text
    assert manifest["source"]["fingerprint"] in text and manifest["detector"]["model"] in text
    assert '"positive_iou": 0.7' in text  # the recipe
    assert "## Known deviations from the paper" in text  # the datasheet
    assert "Copyright (c) 2019 ALFRED" in text and "Copyright (c) 2019 ALFRED" in (exported / "LICENSE").read_text()


def test_export_batches_equal_the_build_batches(exported, built_dataset, tmp_path):
    for context_regions in (K, 4):  # fewer regions than exported: the first ones, as the loader takes them
        build, export = (
            FetchCarryDataset(built_dataset, "train", context_regions),
            open_split(exported, "train", context_regions),
        )
        assert isinstance(export, ExportDataset) and export.samples == build.samples
        vocab = prepare_vocabulary(tmp_path, [s["instruction"] for s in build.samples], TRAIN_SPLIT_VOCAB, 200, True)
        tokenize = make_tokenize(load_tokenizer(vocab, 16))
        for step in range(3):
            indices = batch_indices(step, 8, len(build), seed=0)
            a = collate([build[i] for i in indices], tokenize)
            b = collate([export[i] for i in indices], tokenize)
            for name in ("target", "destination", "target_context", "destination_context"):
                for field in ("features", "geometry", "mask"):
                    x, y = getattr(getattr(a, name), field), getattr(getattr(b, name), field)
                    assert x.dtype == y.dtype and torch.equal(x, y), (step, name, field)
            assert torch.equal(a.y, b.y) and torch.equal(a.text.ids, b.text.ids)
    with pytest.raises(DatasetError, match="--context-regions 17"):
        ExportDataset(exported, "train", K + 1)


@pytest.mark.slow
def test_train_on_the_export_equals_training_on_the_build(exported, built_dataset, tmp_path):
    flags = [
        "--steps",
        "4",
        "--eval-every",
        "2",
        "--hidden",
        "32",
        "--layers",
        "2",
        "--heads",
        "2",
        "--context-regions",
        "4",
        "--max-tokens",
        "16",
        "--lr",
        "1e-3",
        "--seeds",
        "1",
    ]
    for name, data in (("build", built_dataset), ("export", exported)):
        assert main(["train", str(data), "--run-dir", str(tmp_path / name), *flags]) == 0
    a, b = (json.loads((tmp_path / name / "seed-0" / "metrics.json").read_text()) for name in ("build", "export"))
    assert [h["train_loss"] for h in a["history"]] == pytest.approx([h["train_loss"] for h in b["history"]], rel=1e-6)
    assert a["test_samples"] == b["test_samples"] and a["test_accuracy"] == b["test_accuracy"]
    assert (tmp_path / "build/seed-0/vocab.txt").read_bytes() == (tmp_path / "export/seed-0/vocab.txt").read_bytes()
    assert main(["evaluate", str(tmp_path / "export"), "--split", "val"]) == 0


def test_validate_passes_a_clean_export_and_lists_what_is_wrong(exported, tmp_path, capsys):
    assert main(["validate", str(exported)]) == 0
    assert "valid export: 5 Parquet files" in capsys.readouterr().out
    broken = tmp_path / "broken"
    shutil.copytree(exported, broken)
    path = broken / "data" / "val-00000-of-00001.parquet"
    table = pq.read_table(path)
    y = table.column("y").to_pylist()
    y[0] = 1 - y[0]
    column = table.schema.get_field_index("y")
    pq.write_table(
        table.set_column(column, table.schema.field(column), pa.array(y, table.schema.field(column).type)), path
    )
    (broken / "stray.txt").write_text("x")
    capsys.readouterr()
    assert main(["validate", str(broken)]) == 1
    err = capsys.readouterr().err
    assert "data/val-00000-of-00001.parquet: sha256 differs from export.json" in err
    assert "data/val-00000-of-00001.parquet:row 0: labels" in err
    assert "stray.txt: present but not listed in export.json" in err


def test_export_refuses_a_used_folder_and_a_changed_build(built_dataset, exported, tmp_path, capsys):
    assert main(["export", str(built_dataset), "--to", str(exported), "--no-progress"]) == 1
    assert "is not an empty folder" in capsys.readouterr().err
    changed = tmp_path / "changed"
    shutil.copytree(built_dataset, changed)
    with open(changed / "samples" / "test.jsonl", "a") as f:
        f.write("\n")
    assert main(["export", str(changed), "--to", str(tmp_path / "out"), "--no-progress"]) == 1
    assert "samples/test.jsonl: sha256 differs" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_export_is_deterministic(built_dataset, exported, tmp_path):
    again = tmp_path / "again"
    assert (
        main(
            [
                "export",
                str(built_dataset),
                "--to",
                str(again),
                "--shard-rows",
                str(SHARD_ROWS),
                "--row-group-rows",
                "8",
                "--no-progress",
            ]
        )
        == 0
    )
    assert (again / "export.json").read_bytes() == (exported / "export.json").read_bytes()


def test_a_float16_build_exports_float16_features(built_dataset, tmp_path):
    """The features keep the build's dtype: a copy of the build re-stored as float16 (its manifest updated)."""
    from alfredfc.dataset.io import file_checksums, write_json_atomic, write_npy_atomic

    half = tmp_path / "half"
    shutil.copytree(built_dataset, half)
    write_npy_atomic(half / "regions" / "features.npy", np.load(half / "regions" / "features.npy").astype(np.float16))
    manifest = read_manifest(half)
    write_json_atomic(
        half / "manifest.json",
        {**manifest, "features_dtype": "float16", "files": file_checksums(half, signed_files(half))},
    )
    assert main(["validate", str(half)]) == 0
    to = tmp_path / "hub"
    assert main(["export", str(half), "--to", str(to), "--no-progress"]) == 0
    loaded = datasets.load_dataset("parquet", data_files=data_files(to), cache_dir=str(tmp_path / "cache"))
    assert loaded["val"].features["target_context_features"].feature.feature.dtype == "float16"
    assert (
        str(loaded["val"].with_format("arrow")[:1].column("target_context_features").type.value_type.value_type)
        == "halffloat"
    )
    raw = (
        loaded["val"]
        .cast_column("target_image", datasets.Image(decode=False))
        .cast_column("destination_image", datasets.Image(decode=False))
        .with_format("numpy")
    )
    assert_rows_equal_build([raw[i] for i in range(len(raw))], half, "val", None)
    assert_rows_equal_build(pandas_rows(data_files(to)["val"]), half, "val", "float16")
    assert main(["validate", str(to)]) == 0


def test_report_of_an_export(exported, built_dataset, tmp_path):
    """``alfredfc report`` on an export: what its rows hold (kinds, labels, candidates, pictures, provenance)."""
    from helpers import Page, decode_data_uri

    from alfredfc.report.markup import SECTIONS

    page_path = tmp_path / "export.html"
    assert main(["report", str(exported), "--out", str(page_path)]) == 0
    page = Page(page_path.read_text(encoding="utf-8"))
    assert page.sections == [key for key, _ in SECTIONS] and page.scripts == 0
    images = [decode_data_uri(src) for src in page.images]
    assert all(image is not None for image in images)
    samples = {split: read_jsonl(built_dataset / "samples" / f"{split}.jsonl") for split in SPLITS}
    kinds = {(row["split"], row["negative_kind"]) for rows in samples.values() for row in rows}
    assert sum(image.shape[1] == 2 * 300 + 10 for image in images) == len(kinds)  # one picture a kind and split
    words = " ".join(" ".join(page.text).split())
    assert "Not in an export" in words  # rejects, masks and per-type detection need the build's files
    assert (
        " ".join(
            f"{split} samples {n} {len(samples[split])}" for split, n in (("train", 4420), ("val", 642), ("test", 686))
        )
        in words
    )
    manifest = json.loads((built_dataset / "manifest.json").read_text())
    assert manifest["source"]["fingerprint"] in words
