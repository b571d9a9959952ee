"""TP / TN / FP / FN per mode and per sample, and the significance test of ``compare``."""

from __future__ import annotations

import numpy as np
import pytest

from alfredfc.metrics import (
    PairRank,
    Prediction,
    confusion_counts,
    mean_confusion,
    ranking_metrics,
    true_pair_rank,
    welch_p_value,
)


def test_counts_per_mode_per_sample_and_both_modes():
    predictions = [
        Prediction("a", 1, 1, 1, 0.81, 1, 0.9, 0.9),  # target TP, destination TP, sample TP
        Prediction("b", 1, 0, 0, 0.36, 0, 0.9, 0.4),  # target TP, destination TN, sample TN
        Prediction("c", 0, 1, 0, 0.54, 1, 0.6, 0.9),  # target FP, destination TP, sample FP
        Prediction("d", 1, 1, 1, 0.27, 0, 0.3, 0.9),  # target FN, destination TP, sample FN
    ]
    counts = confusion_counts(predictions)
    assert counts["target"] == {"tp": 2, "tn": 0, "fp": 1, "fn": 1}
    assert counts["destination"] == {"tp": 3, "tn": 1, "fp": 0, "fn": 0}
    assert counts["sample"] == {"tp": 1, "tn": 1, "fp": 1, "fn": 1}
    assert counts["both modes"] == {"tp": 5, "tn": 1, "fp": 1, "fn": 1}
    assert sum(counts["both modes"].values()) == 2 * len(predictions)  # the paper's 1372 = 2 x 686
    baseline = confusion_counts([Prediction("a", 1, 1, 1, 0.2, 0), Prediction("b", 0, 1, 0, 0.1, 0)])
    assert baseline == {"sample": {"tp": 0, "tn": 1, "fp": 0, "fn": 1}}  # no per-mode output, no mode counts
    two_seeds = mean_confusion([baseline, {"sample": {"tp": 1, "tn": 1, "fp": 0, "fn": 0}}])
    assert two_seeds == {"sample": {"tp": 0.5, "tn": 1.0, "fp": 0.0, "fn": 0.5}}


def test_welch_p_value():
    # t = -2 with 8 degrees of freedom (equal spreads): two-sided p = 0.0805
    assert welch_p_value([1, 2, 3, 4, 5], [3, 4, 5, 6, 7]) == pytest.approx(0.0805, abs=5e-4)
    assert welch_p_value([0.83, 0.84, 0.82, 0.83, 0.85], [0.79, 0.80, 0.78, 0.79, 0.80]) < 0.01
    assert welch_p_value([0.8], [0.7, 0.6]) is None  # one run has no spread to test against
    assert welch_p_value([0.5, 0.5], [0.5, 0.5]) is None


def test_rank_of_the_best_true_pair_recall_and_mrr():
    p = np.array([[0.9, 0.2, 0.5], [0.8, 0.7, 0.1]])
    true = np.zeros_like(p, dtype=bool)
    assert true_pair_rank(p, true) is None  # no true pair: counted apart
    true[1, 1] = True
    assert true_pair_rank(p, true) == PairRank(above=2)  # 0.9 and 0.8 above it
    true[0, 2] = True
    assert true_pair_rank(p, true) == PairRank(above=2)  # the best-scored true pair counts: 0.7
    true[0, 0] = True
    assert true_pair_rank(p, true) == PairRank(above=0)
    metrics = ranking_metrics([PairRank(0), PairRank(2), PairRank(6), None], [0.1, 0.2, 0.3, 0.2])
    assert metrics["recall@1"] == pytest.approx(1 / 3) and metrics["recall@5"] == pytest.approx(2 / 3)
    assert metrics["mrr"] == pytest.approx((1 + 1 / 3 + 1 / 7) / 3)
    assert metrics["scenes"] == 3 and metrics["scenes_without_true_pair"] == 1
    assert metrics["seconds_per_scene"] == pytest.approx(0.2)
    assert ranking_metrics([None], [])["mrr"] is None


def test_a_tie_never_counts_in_the_true_pairs_favour():
    """Equal scores rank the true pair as a random tie-break would: a constant-score model over 73 x 89 candidates
    gets recall@1 = (true pairs) / (M x N), not 1.0; a tie at the top splits recall@1 between the tied pairs."""
    rng = np.random.default_rng(0)
    ranks = []
    for _ in range(50):
        true = np.zeros((73, 89), dtype=bool)
        true[rng.integers(73), rng.integers(89)] = True
        ranks.append(true_pair_rank(np.full((73, 89), 0.5, np.float32), true))
    assert ranks[0] == PairRank(above=0, tied_true=1, tied_other=73 * 89 - 1)
    metrics = ranking_metrics(ranks, [])
    assert metrics["recall@1"] == pytest.approx(1 / (73 * 89)) and metrics["recall@5"] == pytest.approx(5 / (73 * 89))
    assert metrics["mrr"] == pytest.approx(sum(1 / r for r in range(1, 73 * 89 + 1)) / (73 * 89))  # about 0.0014
    assert metrics["recall@1"] < 0.05 and metrics["mrr"] < 0.05
    two_true = true_pair_rank(np.ones((2, 2)), np.eye(2, dtype=bool))  # 2 true of 4 tied: the first true pair
    assert two_true.recall_at(1) == pytest.approx(1 / 2) and two_true.recall_at(2) == pytest.approx(5 / 6)
    assert two_true.reciprocal() == pytest.approx(1 / 2 + (1 / 3) / 2 + (1 / 6) / 3)
    confident = np.float32([[1 / (1 + np.exp(-20.0)), 1 / (1 + np.exp(-30.0))]])  # float32 rounds both to 1.0
    assert true_pair_rank(confident, np.array([[True, False]])).recall_at(1) == pytest.approx(1 / 2)


def test_test_accuracy_per_task_type_in_the_comparison():
    """ALFRED-fc+ mixes six task types: accuracy per type of the sample's episode, and compare's table of it."""
    from alfredfc.alfred.manifest import task_type_of
    from alfredfc.metrics import Prediction
    from alfredfc.training.predict import accuracy_per
    from alfredfc.training.results import comparison_table, summarise

    samples = [
        {"episode": f"valid_seen/{t}-Mug-None-Desk-1/trial_T{k}"}
        for k, t in enumerate(["pick_two_obj_and_place"] * 3 + ["pick_heat_then_place_in_recep"])
    ]
    right = [1, 1, 0, 0]
    predictions = [Prediction(f"s{k}", 1, 1, 1, 0.9, r) for k, r in enumerate(right)]
    per_type = accuracy_per(predictions, samples, lambda sample: task_type_of(sample["episode"]))
    assert per_type == {
        "pick_heat_then_place_in_recep": {"accuracy": 0.0, "samples": 1},
        "pick_two_obj_and_place": {"accuracy": 2 / 3, "samples": 3},
    }
    run = {
        "seed": 0,
        "shuffle_labels": False,
        "parameters": 10,
        "test_accuracy": 0.5,
        "val_accuracy": 0.5,
        "test_confusion": {},
        "test_per_task_type": per_type,
    }
    older = {key: value for key, value in run.items() if key != "test_per_task_type"}  # a run from before
    table = comparison_table([summarise("shefu", [run, {**run, "seed": 1}]), summarise("tdu", [older])])
    assert "pick_two_obj_and_place" in table and "shefu 66.7 (3)" in table and "tdu -" in table
