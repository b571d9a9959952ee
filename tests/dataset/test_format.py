"""The output format's one declaration (``alfredfc.dataset.format``) against the table of docs/format.md that
users read, and the line reader's refusals, each naming the file and line."""

from __future__ import annotations

import pytest
from helpers import REPO

from alfredfc.dataset.format import MANIFEST, MANIFEST_KEYS, PAIR_FIELDS, PAIRS, REGIONS, REJECTS, SAMPLE_FIELDS, SPLITS
from alfredfc.dataset.io import read_jsonl
from alfredfc.errors import DatasetError

FORMAT_PAGE = REPO / "docs" / "format.md"


def _table_row(path: str) -> str:
    rows = [line for line in FORMAT_PAGE.read_text(encoding="utf-8").splitlines() if line.startswith(f"| `{path}` |")]
    assert len(rows) == 1, f"docs/format.md has no single row for {path}"
    return rows[0]


def test_docs_format_documents_every_file_field_and_array():
    assert _table_row(REJECTS)
    manifest = _table_row(MANIFEST)
    assert [key for key in MANIFEST_KEYS if f"`{key}`" not in manifest] == []
    pairs = _table_row(PAIRS)
    assert [name for name in PAIR_FIELDS if f"`{name}`" not in pairs] == []
    samples = _table_row("samples/{" + ",".join(SPLITS) + "}.jsonl")
    assert [name for name in SAMPLE_FIELDS if f"`{name}`" not in samples] == []
    regions = _table_row("regions/*.npy")
    for name, array in REGIONS.items():
        shape = "[" + ", ".join(["R", *map(str, array.shape)]) + "]"
        assert f"`{name}` {shape}" + ("" if array.dtype is None else f" {array.dtype}") in regions, name


def test_read_jsonl_names_the_file_and_the_line(tmp_path):
    path = tmp_path / PAIRS
    with pytest.raises(DatasetError, match=f"{path}: file not found"):
        read_jsonl(path)
    path.write_text('{"episode": "a"}\n\n{"episode": \n', encoding="utf-8")
    with pytest.raises(DatasetError, match=rf"{PAIRS}:3: not valid JSON"):
        read_jsonl(path)
    path.write_text('{"episode": "a"}\n{"scene": 1}\n', encoding="utf-8")
    assert read_jsonl(path) == [{"episode": "a"}, {"scene": 1}]
    with pytest.raises(DatasetError, match=rf"{PAIRS}:2: missing episode"):
        read_jsonl(path, required=("episode",))
