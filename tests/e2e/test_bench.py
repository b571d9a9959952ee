"""The bench scripts run as a user runs them (``python bench/NAME.py``), at tiny sizes, and end with their summary."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from helpers import (
    BOX_NOISE_PX,
    FEATURE_NOISE,
    SCORE_NOISE,
    needs_shared,
    real_trials_plus_build,
    write_tiny_dataset,
)

from alfredfc.cli import main
from alfredfc.dataset.io import read_jsonl
from alfredfc.paths import RECIPES_DIR

BENCH = RECIPES_DIR.parent / "bench"


def run_bench(name: str, *args: str) -> list[str]:
    result = subprocess.run(
        [sys.executable, str(BENCH / name), *args], capture_output=True, text=True, timeout=1800
    )  # a hang guard, not a timing
    assert result.returncode == 0, result.stderr[-3000:]
    lines = result.stdout.strip().splitlines()
    assert lines[-1].startswith("summary: "), result.stdout
    return lines


@pytest.mark.slow
def test_bench_detect_checks_the_stage_against_the_naive_loop():
    tiny = (
        "--frames",
        "2",
        "--backbone",
        "resnet18",
        "--min-size",
        "128",
        "--naive-min-size",
        "128",
        "--proposals",
        "100",
        "--naive-proposals",
        "100",
        "--threads",
        "2",
        "--amp",
    )
    summary = run_bench("bench_detect.py", *tiny)[-1]
    assert "outputs agree to float rounding: yes" in summary and "amp " in summary and "x naive" in summary


@pytest.mark.slow
def test_bench_float_noise_stays_within_half_the_suites_tolerances():
    """Two float32 runs differ by at most twice the float64 distance, or by what batching gives: half the suite's
    tolerances (tests/helpers.py) on this CPU, or they are too tight for it."""
    summary = run_bench("bench_float_noise.py", "--frames", "2", "--min-size", "128")[-1]
    # fc6, boxes, scores against float64, then batched against one by one (the summary's e-notation figures)
    figures = [float(x) for x in re.findall(r"\d\.\d\de[-+]\d\d", summary)]
    assert len(figures) == 6, summary
    two_runs = [max(2 * f64, batched) for f64, batched in zip(figures[:3], figures[3:])]
    assert all(
        2 * noise <= tolerance for noise, tolerance in zip(two_runs, (FEATURE_NOISE, BOX_NOISE_PX, SCORE_NOISE))
    ), summary


@pytest.mark.slow
def test_bench_detect_reports_matches_when_settings_differ():
    tiny = (
        "--frames",
        "2",
        "--backbone",
        "resnet18",
        "--min-size",
        "96",
        "--naive-min-size",
        "128",
        "--proposals",
        "50",
        "--naive-proposals",
        "100",
        "--threads",
        "2",
    )
    assert "naive detections matched by the stage" in run_bench("bench_detect.py", *tiny)[-1]


# a tiny detector against a backend: float32, bfloat16 and the backend only (no naive loop)
TINY_BACKEND_RUN = (
    *("--frames", "2", "--backbone", "resnet18", "--min-size", "96", "--max-size", "96", "--proposals", "50"),
    *("--threads", "2", "--skip-naive", "--score-threshold", "0.0"),
)


@pytest.mark.slow
def test_bench_detect_holds_a_backend_against_float32_and_bfloat16():
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    lines = run_bench(
        "bench_detect.py", *TINY_BACKEND_RUN, "--calibration-frames", "2", "--backend", "onnxruntime-int8"
    )
    rows = {line.split()[0]: line for line in lines if "frames/s" in line}
    assert set(rows) == {"float32", "bfloat16", "onnxruntime-int8"}
    assert "float32 detections matched" in rows["onnxruntime-int8"] and "fc6 rel. error" in rows["bfloat16"]
    assert re.fullmatch(r"summary: onnxruntime-int8 \d+\.\d\dx float32, \d+\.\d% matched", lines[-1])


@pytest.mark.slow
def test_bench_detect_takes_frames_and_ground_truth_from_a_root_and_measures_the_floor(synth_root):
    pytest.importorskip("openvino")
    lines = run_bench(
        "bench_detect.py", *TINY_BACKEND_RUN, "--backend", "openvino-bf16", "--floor", "--alfred-root", str(synth_root)
    )
    rows = {line.split()[0]: line for line in lines if "frames/s" in line}
    assert set(rows) == {"float32", "bfloat16", "maps", "openvino-bf16"}
    assert "float32 detections matched" in rows["maps"]
    boxes = re.search(r"\((\d+) ground-truth boxes", lines[-2])
    assert boxes is not None and int(boxes.group(1)) > 0, lines[-2]  # the replay's objects, of every type
    assert re.fullmatch(r"summary: openvino-bf16 \d+\.\d\dx float32, \d+\.\d% matched", lines[-1])


@pytest.mark.slow
def test_bench_labels_compares_two_builds_region_by_region(tmp_path):
    first = write_tiny_dataset(tmp_path / "first", seed=0, pairs=(4, 2, 2))
    second = write_tiny_dataset(tmp_path / "second", seed=0, pairs=(4, 2, 2))
    assert run_bench("bench_labels.py", str(first), str(second))[-1].startswith("summary: 100.0% of ")
    iou = np.load(second / "regions" / "iou.npy")
    positives = np.flatnonzero(iou >= 0.7)
    np.save(second / "regions" / "iou.npy", np.where(np.isin(np.arange(len(iou)), positives[:3]), 0.5, iou))
    lines = run_bench("bench_labels.py", str(first), str(second))
    counts = [re.search(r"positive / negative / unused (\d+) / (\d+) / (\d+)", line).groups() for line in lines[:2]]
    assert int(counts[0][0]) - int(counts[1][0]) == 3 and int(counts[1][2]) - int(counts[0][2]) == 3
    share = float(re.search(r"summary: ([\d.]+)% of (\d+) regions", lines[-1]).group(1))
    assert share < 100.0


@pytest.mark.slow
def test_bench_build_reports_each_size():
    lines = run_bench("bench_build.py", "--episodes", "2", "3", "--min-size", "96", "--backbone", "resnet18")
    assert [line.split(",")[0] for line in lines[-3:-1]] == ["2 episodes", "3 episodes"]
    assert "s/pair" in lines[-1] and "peak RSS" in lines[-1] and "non-detect share" in lines[-1]


@pytest.mark.slow
def test_bench_build_compares_backends():
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    lines = run_bench(
        "bench_build.py",
        "--episodes",
        "2",
        "--min-size",
        "96",
        "--backbone",
        "resnet18",
        "--backends",
        "torch",
        "onnxruntime-int8",
    )
    assert [line.split(":")[0] for line in lines[1:3]] == ["torch", "onnxruntime-int8"]
    assert re.match(r"onnxruntime-int8: s/pair [\d.]+-[\d.]+, [\d.]+-[\d.]+x torch's speed", lines[3])


@pytest.mark.slow
def test_bench_export_reports_each_size(tmp_path):
    pytest.importorskip("datasets")
    lines = run_bench("bench_export.py", "--episodes", "4", "6", "--work-dir", str(tmp_path))
    assert [line.split(":")[0] for line in lines[-3:-1]] == ["4 episodes", "6 episodes"]
    assert "peak RSS" in lines[-1] and "x the rows" in lines[-1]


NUMBER = r"(\d+(?:\.\d+)?)"


@pytest.mark.slow
def test_bench_train_reports_both_models_rates():
    lines = run_bench("bench_train.py", "--steps", "1", "--threads", "2")
    figures = re.fullmatch(
        rf"summary: shefu {NUMBER} steps/s \(20000 steps {NUMBER} min\), {NUMBER} ms/sample; "
        rf"tdu {NUMBER} steps/s \(20000 steps {NUMBER} min\), {NUMBER} ms/sample "
        r"\(2 CPU threads\)",
        lines[-1],
    )
    assert figures, lines[-1]
    values = [float(v) for v in figures.groups()]
    assert all(v > 0 for v in values), values
    for rate, minutes in (values[0:2], values[3:5]):  # the recipe's 20000 steps at the measured rate
        assert minutes == pytest.approx(20000 / rate / 60, rel=0.05, abs=0.1)


@pytest.mark.slow
def test_bench_mask_scores_the_real_sample_and_a_synthetic_root():
    """On the vendored real frames (every machine) and a 2-episode synthetic root: every printed real placement is
    scored, and the summary's means are the means of the kept placements it printed."""
    real = RECIPES_DIR.parent / "tests" / "fixtures" / "alfred-real-frames"
    lines = run_bench("bench_mask.py", "--episodes", "2", "--real", str(real))
    rows = [
        re.search(rf"iou={NUMBER} confidence={NUMBER} (kept|REJECTED)", line)
        for line in lines
        if line.startswith("real  ")
    ]
    assert rows and all(rows), lines
    kept = [float(row.group(1)) for row in rows if row.group(3) == "kept"]
    assert all(0.0 <= float(row.group(1)) <= 1.0 and 0.0 <= float(row.group(2)) <= 1.0 for row in rows)
    for label in ("synthetic, with pickup frames", "synthetic, put block only"):
        (line,) = [line for line in lines if line.startswith(label)]
        counts = dict(re.findall(r"(\w+)=(\d+)\b(?!\.)", line))
        assert int(counts["placements"]) == 2
        assert int(counts["kept"]) + int(counts["rejected_uncertain"]) + int(counts["not_found"]) == 2, line
    summary = lines[-1].removeprefix("summary: estimated-mask mean IoU of the kept masks: ")
    means = dict(part.rsplit(" ", 1) for part in summary.split(", "))
    assert set(means) == {"real", "with pickup frames", "put block only"}
    assert means["real"] == (f"{sum(kept) / len(kept):.3f}" if kept else "-")
    assert all(v == "-" or 0.0 <= float(v) <= 1.0 for v in means.values()), means


@pytest.mark.slow
def test_bench_synth_reports_episodes_per_second():
    lines = run_bench("bench_synth.py", "--episodes", "2")
    rates = {}
    for line in lines[:-1]:
        found = re.fullmatch(rf"replay_masks=(True|False): 2 episodes in {NUMBER} s = {NUMBER} episodes/s", line)
        assert found, line
        seconds, rate = float(found.group(2)), float(found.group(3))
        # the seconds are printed to 0.01 and the rate to 0.1, each from the unrounded time: the rate lies within
        # what the two roundings allow (at 0.09 s, 2 / 0.085 to 2 / 0.095, and 0.05 either side)
        low, high = 2 / (seconds + 0.005) - 0.05, 2 / max(seconds - 0.005, 1e-9) + 0.05
        assert seconds > 0 and low <= rate <= high, line
        rates[found.group(1)] = found.group(3)
    assert lines[-1] == f"summary: {rates['False']} episodes/s without replay masks, {rates['True']} with them"


@pytest.mark.slow
def test_bench_rank_compares_shefu_with_the_baseline(tmp_path):
    summary = run_bench("bench_rank.py", "--m", "3", "--n", "4", "--work-dir", str(tmp_path / "vocab"))[-1]
    assert "M=3 N=4: shefu" in summary and "tdu / shefu =" in summary


@pytest.mark.slow
def test_bench_negatives_on_the_real_json(shared_alfred):
    lines = run_bench("bench_negatives.py", "--alfred-root", str(shared_alfred), "--seeds", "1")
    after = next(line for line in lines if line.startswith("after seed 0"))
    assert "positive per-mode labels 686 of 1372" in after and "negatives (0, 0) 343 of 343" in after
    assert "val pairs sharing a task folder with train 0 of" in after and "after 0.0%" in lines[-1]


@pytest.mark.slow
@needs_shared("alfred-real-pixels/full_2.1.0")
def test_bench_referents_counts_the_real_trials_clear_misses(tmp_path):
    """The real trials built with the six task types (oracle regions): one line per task type, the pick-two pair's
    referents known, and the summary the sum of the lines."""
    out = tmp_path / "plus"
    assert main(real_trials_plus_build(out)) == 0
    lines = run_bench("bench_referents.py", str(out))
    rows = [
        re.search(
            r"plus (\w+): pairs (\d+) \(referents known (\d+)\), target clear misses (\d+), of the "
            r"target's class (\d+)",
            line,
        )
        for line in lines[:-1]
    ]
    assert all(rows) and len(rows) == 3, lines
    # both placements of the pick-two trial build with replay masks (issue 32), each with its referents known
    assert [(r.group(1), r.group(3)) for r in rows if r.group(1).startswith("pick_two")] == [
        ("pick_two_obj_and_place", "2")
    ]
    assert lines[-1] == (
        f"summary: target clear misses of the target's class {sum(int(r.group(5)) for r in rows)} "
        f"of {sum(int(r.group(4)) for r in rows)}"
    )


@pytest.mark.slow
def test_bench_cues_measures_the_clear_misses_area_against_the_true_regions(built_dataset):
    lines = run_bench("bench_cues.py", str(built_dataset))
    frames = [
        re.search(r"^(\w+): clear misses per frame ([\d.]+); .* (\d+)% \(median ratio", line) for line in lines[:2]
    ]
    assert [f.group(1) for f in frames] == ["target", "destination"] and all(float(f.group(2)) > 0 for f in frames)
    kinds = {line.split(" of kind ")[1].split(":")[0] for line in lines if line.startswith("test target")}
    assert kinds <= {"none", "region", "instruction", "both"} and "none" in kinds
    assert lines[-1].startswith(f"summary: random clear miss within 2x area: target {frames[0].group(3)}%")


@pytest.mark.slow
def test_bench_binding_finds_the_words_of_the_types_and_nothing_once_they_are_shuffled(tmp_path):
    """The probe on the planted build (its instructions name the true types, every type in every split), then on a
    copy whose instructions are shuffled among the samples of each split (the words then name nothing): it must
    get both the test positives and the test instruction negatives, and lose them once shuffled. (On the shared
    test build the val and test types are unseen in train, so rejecting everything would pass there.)"""
    data = write_tiny_dataset(tmp_path / "planted", seed=0)
    lines = run_bench("bench_binding.py", str(data))
    assert [line.split(":")[0] for line in lines[:-1]] == [
        f"{split} {kind}" for split in ("train", "val", "test") for kind in ("none", "instruction")
    ]

    def test_accuracies(lines):
        found = re.search(r"gets ([\d.]+)% of the test instruction negatives and ([\d.]+)% of the test", lines[-1])
        return float(found.group(1)), float(found.group(2))

    shuffled = tmp_path / "shuffled"
    (shuffled / "samples").mkdir(parents=True)
    (shuffled / "pairs.jsonl").write_bytes((data / "pairs.jsonl").read_bytes())
    rng = np.random.default_rng(0)
    for split in ("train", "val", "test"):
        samples = list(read_jsonl(data / f"samples/{split}.jsonl"))
        texts = [samples[i]["instruction"] for i in rng.permutation(len(samples))]
        lines_out = [json.dumps({**s, "instruction": t}) for s, t in zip(samples, texts)]
        (shuffled / f"samples/{split}.jsonl").write_text("\n".join(lines_out) + "\n")
    seen, blind = test_accuracies(lines), test_accuracies(run_bench("bench_binding.py", str(shuffled)))
    assert min(seen) >= 90.0 and sum(blind) / 2 <= 75.0, (seen, blind)
