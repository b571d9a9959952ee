"""Finished datasets under split, export and merge: a corrupted or re-signed dataset is refused with one line naming
the file, and validate finds what a build would never write."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from helpers import (
    build_args,
)

from alfredfc.cli import main
from alfredfc.dataset.format import WORK, signed_files
from alfredfc.dataset.io import file_checksums, read_jsonl, write_json_atomic

# ---------------------------------------------------------------- finished datasets under split and merge


def _flip_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _drop_line(path: Path) -> None:
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[1:]))


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


CORRUPTIONS = {
    "regions/features.npy": _flip_byte,
    "samples/train.jsonl": _drop_line,
    "regions/iou.npy": _truncate,
    "pairs.jsonl": _truncate,
    "manifest.json": _truncate,
}


@pytest.mark.parametrize("relative", CORRUPTIONS)
def test_split_refuses_a_corrupted_dataset(built_dataset, tmp_path, capsys, relative):
    out = tmp_path / "dataset"
    shutil.copytree(built_dataset, out)
    CORRUPTIONS[relative](out / relative)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(["split", str(out), "--seed", "3"]) == 1
    error = capsys.readouterr().err
    assert error.startswith("alfredfc split: error: ") and error.count("\n") == 1 and relative in error, error
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before  # nothing re-signed
    assert main(["validate", str(out)]) == 1


def _flip_label(split: str, line: int, label: str):
    def edit(out: Path) -> None:
        path = out / "samples" / f"{split}.jsonl"
        rows = read_jsonl(path)
        rows[line][label] = 1 - rows[line][label]
        path.write_text("".join(json.dumps(row) + "\n" for row in rows))

    return edit


@pytest.mark.slow
@pytest.mark.parametrize(
    ("edit", "where"),
    [
        (_flip_label("train", 1, "y"), "samples/train.jsonl:2"),
        (_flip_label("test", 0, "y_targ"), "samples/test.jsonl:1"),
    ],
)
def test_split_and_export_refuse_a_re_signed_dataset_that_fails_validation(
    built_dataset, tmp_path, capsys, edit, where
):
    """A careless edit (y != y_targ AND y_dest) with the manifest re-signed passes the checksums: split and export
    run validate's semantic checks too, so the edit is refused, not laundered."""
    out = tmp_path / "dataset"
    shutil.copytree(built_dataset, out)
    edit(out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["files"] = file_checksums(out, signed_files(out))
    write_json_atomic(out / "manifest.json", manifest)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    for argv, action in (
        (["split", str(out), "--seed", "3"], "re-split and re-sign"),
        (["export", str(out), "--to", str(tmp_path / "export")], "export"),
    ):
        assert main(argv) == 1
        error = capsys.readouterr().err
        assert error.startswith(f"alfredfc {argv[0]}: error: {out / where}: ") and error.count("\n") == 1, error
        assert f"refusing to {action} a dataset that fails validation" in error
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert not (tmp_path / "export").exists()


@pytest.mark.slow
def test_merge_refuses_a_truncated_shard_chunk(synth_root, tmp_path, capsys):
    shards = [tmp_path / f"shard-{i}" for i in range(2)]
    for i, shard in enumerate(shards):
        assert main(build_args(synth_root, shard, "--limit", "4", "--num-shards", "2", "--shard-index", str(i))) == 0
    chunk = shards[0] / WORK / "chunks" / "000000.npz"
    _truncate(chunk)
    capsys.readouterr()
    assert main(["merge", "--out", str(tmp_path / "merged"), *map(str, shards)]) == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and f"{chunk}: sha256 differs from shard.json" in error, error
    assert not (tmp_path / "merged" / "manifest.json").exists()


def test_validate_finds_an_episode_in_neither_pairs_nor_rejects(built_dataset, tmp_path, capsys):
    out = tmp_path / "dataset"
    shutil.copytree(built_dataset, out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["source"]["episodes"] += 1  # as if the scan had found one more episode than the files account for
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert main(["validate", str(out)]) == 1
    episodes = manifest["source"]["episodes"]
    assert (
        f"rejects.jsonl: pairs.jsonl and the scan/extract rejects hold {episodes - 1} (episode, placement) keys, "
        f"the scan found {episodes}"
    ) in capsys.readouterr().err
