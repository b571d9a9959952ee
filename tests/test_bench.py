"""The bench scripts run as a user runs them (``python bench/NAME.py``), at tiny sizes, and end with their summary."""

from __future__ import annotations

import subprocess
import sys

import pytest

from alfredfc.paths import RECIPES_DIR

pytestmark = pytest.mark.slow  # end-to-end: `pytest -m "not slow"` leaves this module out

BENCH = RECIPES_DIR.parent / "bench"


def run_bench(name: str, *args: str) -> list[str]:
    result = subprocess.run([sys.executable, str(BENCH / name), *args], capture_output=True, text=True,
                            timeout=1800)  # a hang guard, not a timing
    assert result.returncode == 0, result.stderr[-3000:]
    lines = result.stdout.strip().splitlines()
    assert lines[-1].startswith("summary: "), result.stdout
    return lines


def test_bench_detect_checks_the_stage_against_the_naive_loop():
    tiny = ("--frames", "2", "--backbone", "resnet18", "--min-size", "128", "--naive-min-size", "128",
            "--proposals", "100", "--naive-proposals", "100", "--threads", "2", "--amp")
    summary = run_bench("bench_detect.py", *tiny)[-1]
    assert "outputs agree to float rounding: yes" in summary and "amp " in summary and "x naive" in summary


def test_bench_detect_reports_matches_when_settings_differ():
    tiny = ("--frames", "2", "--backbone", "resnet18", "--min-size", "96", "--naive-min-size", "128",
            "--proposals", "50", "--naive-proposals", "100", "--threads", "2")
    assert "naive detections matched by the stage" in run_bench("bench_detect.py", *tiny)[-1]


def test_bench_build_reports_each_size():
    lines = run_bench("bench_build.py", "--episodes", "2", "3", "--min-size", "96", "--backbone", "resnet18")
    assert [line.split(",")[0] for line in lines[-3:-1]] == ["2 episodes", "3 episodes"]
    assert "s/pair" in lines[-1] and "peak RSS" in lines[-1] and "non-detect share" in lines[-1]


def test_bench_export_reports_each_size(tmp_path):
    pytest.importorskip("datasets")
    lines = run_bench("bench_export.py", "--episodes", "4", "6", "--work-dir", str(tmp_path))
    assert [line.split(":")[0] for line in lines[-3:-1]] == ["4 episodes", "6 episodes"]
    assert "peak RSS" in lines[-1] and "x the rows" in lines[-1]


@pytest.mark.parametrize("name, args", [
    ("bench_train.py", ("--steps", "1")),
    ("bench_mask.py", ("--episodes", "2")),
    ("bench_synth.py", ("--episodes", "2")),
])
def test_small_benches_end_with_their_summary(name, args):
    run_bench(name, *args)


def test_bench_rank_compares_shefu_with_the_baseline(tmp_path):
    summary = run_bench("bench_rank.py", "--m", "3", "--n", "4", "--work-dir", str(tmp_path / "vocab"))[-1]
    assert "M=3 N=4: shefu" in summary and "tdu / shefu =" in summary
