"""Determinism: the same inputs and seed give the same bytes whatever ``--workers`` says (run-to-run identity and
another seed giving other splits are held by tests/e2e/test_build.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import build_args

from alfredfc.cli import main


def tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_worker_counts_give_byte_identical_builds(synth_root, tmp_path):
    outputs = {}
    for workers in ("1", "3"):
        out = tmp_path / f"workers-{workers}"
        assert main(build_args(synth_root, out, "--limit", "4", "--workers", workers)) == 0
        outputs[workers] = tree(out)
    assert outputs["1"] == outputs["3"] and "regions/features.npy" in outputs["1"]


def test_workers_must_be_positive(synth_root, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(build_args(synth_root, tmp_path / "out", "--workers", "0"))
    assert exit_info.value.code == 2
    assert "argument --workers: must be at least 1 and at most 1024, got 0" in capsys.readouterr().err
