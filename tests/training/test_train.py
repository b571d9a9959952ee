"""The training app end to end through ``alfredfc.cli.main`` on a tiny dataset with a planted signal."""

from __future__ import annotations

import json
import sys

import pytest
import torch
from helpers import TINY_TRAIN_FLAGS, quick_train_args, write_tiny_dataset

from alfredfc.cli import main
from alfredfc.metrics import welch_p_value


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny"), seed=0)


@pytest.mark.slow
def test_short_training_run_loss_falls_and_writes_outputs(tiny, tmp_path, capsys):
    run_dir = tmp_path / "shefu"
    assert main(["train", str(tiny), "--run-dir", str(run_dir), "--steps", "80", *TINY_TRAIN_FLAGS]) == 0
    seed_dir = run_dir / "seed-0"
    metrics = json.loads((seed_dir / "metrics.json").read_text())
    losses = [h["train_loss"] for h in metrics["history"]]
    assert len(losses) == 4 and losses[-1] < 0.92 * losses[0], losses
    assert (seed_dir / "curve.png").stat().st_size > 1000 and (seed_dir / "vocab.txt").is_file()
    assert metrics["best_step"] in (20, 40, 60, 80) and 0.0 <= metrics["test_accuracy"] <= 1.0
    config = json.loads((seed_dir / "config.json").read_text())
    assert config["recipe"]["model"]["hidden"] == 64 and config["model"]["kind"] == "shefu"
    state = torch.load(seed_dir / "best.pt", weights_only=True)
    assert all(isinstance(v, torch.Tensor) for v in state.values())
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["test_accuracy_mean"] == metrics["test_accuracy"]
    assert "test accuracy" in capsys.readouterr().out

    ranking = metrics["test_ranking"]  # each test pair's 2 instructions, one true pair among 6 x 6 each
    assert ranking["scenes"] == 2 * 12 and ranking["scenes_without_true_pair"] == 0
    assert 1 / 36 <= ranking["mrr"] <= 1 and 0 <= ranking["recall@1"] <= ranking["recall@5"] <= 1

    assert main(["evaluate", str(run_dir), "--split", "test"]) == 0
    out = capsys.readouterr().out
    assert f"test accuracy {100 * metrics['test_accuracy']:.1f} +- 0.0 %" in out
    assert f"recall@1 {100 * ranking['recall@1']:.1f} +- 0.0 %" in out and "both modes: TP + FN = " in out
    assert main(["compare", str(run_dir)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "R@1 [%]" in lines[0] and "MRR" in lines[0] and "shefu" in lines[1]
    assert f"{100 * ranking['recall@1']:.1f} +- 0.0" in lines[1]


def test_on_a_default_build_the_counts_satisfy_the_papers_identity(built_dataset, tmp_path, capsys):
    """Every negative (0, 0), each mode 50/50: TP + FN = TN + FP = the test samples, summed over both modes."""
    run_dir = tmp_path / "shefu"
    assert main(quick_train_args(built_dataset, run_dir)) == 0
    metrics = json.loads((run_dir / "seed-0" / "metrics.json").read_text())
    both, samples = metrics["test_confusion"]["both modes"], metrics["test_samples"]
    assert both["tp"] + both["fn"] == both["tn"] + both["fp"] == samples
    capsys.readouterr()
    assert main(["evaluate", str(run_dir)]) == 0
    assert f"both modes: TP + FN = {samples}, TN + FP = {samples}" in capsys.readouterr().out
    assert metrics["test_ranking"]["scenes"] > 0


@pytest.mark.slow
def test_resumed_run_equals_the_uninterrupted_one(tiny, tmp_path, capsys):
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    flags = [*TINY_TRAIN_FLAGS, "--model", "tdu", "--eval-every", "10"]
    assert main(["train", str(tiny), "--run-dir", str(whole), "--steps", "20", *flags]) == 0
    assert main(["train", str(tiny), "--run-dir", str(resumed), "--steps", "10", *flags]) == 0
    assert torch.load(resumed / "seed-0" / "last.pt", weights_only=True)["step"] == 10  # stopped half way
    capsys.readouterr()
    assert main(["train", str(tiny), "--run-dir", str(resumed), "--steps", "20", *flags]) == 0
    assert "starting at step 10" in capsys.readouterr().err  # resumed, not restarted
    a = torch.load(whole / "seed-0" / "last.pt", weights_only=True)
    b = torch.load(resumed / "seed-0" / "last.pt", weights_only=True)
    assert a["step"] == b["step"] == 20
    assert (whole / "seed-0" / "vocab.txt").read_bytes() == (resumed / "seed-0" / "vocab.txt").read_bytes()
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
    capsys.readouterr()
    assert (
        main(["train", str(tiny), "--run-dir", str(resumed), "--steps", "20", *flags, "--set", "train.beta1=0.5"]) == 1
    )
    error = capsys.readouterr().err
    assert error.startswith("alfredfc train: error: ") and "another configuration" in error, error


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["shefu-no-head", "shefu-no-tail"])
def test_ablations_train_and_two_seeds_give_mean_and_std(tiny, tmp_path, kind):
    run_dir = tmp_path / kind
    assert (
        main(
            [
                "train",
                str(tiny),
                "--run-dir",
                str(run_dir),
                "--steps",
                "10",
                *TINY_TRAIN_FLAGS,
                "--seeds",
                "2",
                "--model",
                kind,
            ]
        )
        == 0
    )
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["seeds"] == [0, 1] and summary["model"] == kind and len(summary["test_accuracy"]) == 2


@pytest.mark.slow
def test_default_is_five_seeds_and_compare_prints_p_value_and_counts(tiny, tmp_path, capsys):
    flags = [flag for flag in TINY_TRAIN_FLAGS if flag not in ("--seeds", "1")]  # the default: the paper's five runs
    for kind in ("shefu", "tdu"):
        assert (
            main(["train", str(tiny), "--run-dir", str(tmp_path / kind), "--model", kind, "--steps", "3", *flags]) == 0
        )
    summaries = {kind: json.loads((tmp_path / kind / "summary.json").read_text()) for kind in ("shefu", "tdu")}
    assert summaries["shefu"]["seeds"] == [0, 1, 2, 3, 4] and len(summaries["tdu"]["test_confusion"]) == 5
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "shefu"), str(tmp_path / "tdu")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[-1] == "shefu" and "Welch's t-test" in lines[3]
    p = welch_p_value(summaries["shefu"]["test_accuracy"], summaries["tdu"]["test_accuracy"])
    assert lines[2].split()[-1] == ("spread)" if p is None else f"{p:.2g}")  # "n/a (needs 2+ seeds and some spread)"
    shefu_counts, tdu_counts = lines[6].split()[1:], lines[7].split()[1:]
    assert len(shefu_counts) == 4 and tdu_counts[:3] == ["-", "-", "-"]  # the baseline has no per-mode output
    samples = summaries["shefu"]["test_confusion"][0]["sample"]
    assert sum(float(v) for v in shefu_counts[3].split("/")) == pytest.approx(sum(samples.values()))


@pytest.mark.slow
def test_cli_errors_are_one_line_and_exit_1(tiny, tmp_path, capsys):
    """The CLI's one handler: an AlfredfcError or OSError prints `alfredfc COMMAND: error: MESSAGE`, exit 1."""
    assert main(["compare", str(tmp_path)]) == 1
    assert (
        capsys.readouterr().err == f"alfredfc compare: error: {tmp_path / 'summary.json'}: not found; train that "
        "run first\n"
    )
    assert main(["detector", "eval", "--alfred-root", str(tmp_path), "--weights", str(tmp_path / "w.pth")]) == 1
    error = capsys.readouterr().err
    assert error.startswith("alfredfc detector eval: error: ") and error.count("\n") == 1, error
    run = tmp_path / "run"
    assert (
        main(["train", str(tiny), "--run-dir", str(run), "--steps", "2", *TINY_TRAIN_FLAGS, "--eval-every", "1"]) == 0
    )
    last = run / "seed-0" / "last.pt"
    last.write_bytes(last.read_bytes()[:100])  # a checkpoint cut short (the shared resume refuses it)
    capsys.readouterr()
    assert (
        main(["train", str(tiny), "--run-dir", str(run), "--steps", "3", *TINY_TRAIN_FLAGS, "--eval-every", "1"]) == 1
    )
    error = capsys.readouterr().err
    assert error.startswith(f"alfredfc train: error: {last}: cannot resume from this checkpoint"), error


def test_the_curve_is_drawn_with_matplotlib_and_skipped_saying_why_without_it(tmp_path, monkeypatch, capsys):
    from alfredfc.training.trainer import write_curve

    history = [{"step": s, "train_loss": 1.0 / (s + 1), "val_loss": 1.2 / (s + 1), "val_accuracy": 0.5} for s in (0, 1)]
    assert write_curve(history, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").read_bytes().startswith(b"\x89PNG")
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # a plain install: the plot extra absent
    assert not write_curve(history, tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()
    assert "none.png not drawn: it needs matplotlib" in capsys.readouterr().err
