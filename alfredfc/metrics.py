"""What the paper reports about a trained model beyond accuracy: TP / TN / FP / FN counts per mode and per sample,
and the significance of a difference between two models over their seeds; and what it does not report, the
ranking of a true candidate pair (recall@k, MRR; scored by alfredfc.rank.rank_split), ties broken at random.

The paper's counts (453 + 662 + 24 + 233 = 1372 = 2 x 686 test samples) are per mode, summed over the target and
the destination mode; the baseline predicts only y, so it has per-sample counts alone.
"""

from __future__ import annotations

import math
import statistics
import warnings
from dataclasses import dataclass

import numpy as np

COUNTS = ("tp", "tn", "fp", "fn")
MODES = ("target", "destination")
CONFUSION_COLUMNS = (*MODES, "both modes", "sample")
SIGNIFICANCE_TEST = "Welch's t-test (two-sided) on the per-seed test accuracies"


@dataclass(frozen=True)
class Prediction:
    """One test sample as a model saw it; ``p_targ``/``p_dest`` are None for the baseline (no per-mode output)."""

    sample_id: str
    y_targ: int
    y_dest: int
    y: int
    p: float  # probability that y = 1 (SHeFU: p_targ * p_dest)
    y_hat: int
    p_targ: float | None = None
    p_dest: float | None = None

    def mode(self, mode: str) -> tuple[int, int | None]:
        """(true label, predicted label or None) of ``mode``: target, destination or sample."""
        if mode == "sample":
            return self.y, self.y_hat
        truth, p = (self.y_targ, self.p_targ) if mode == "target" else (self.y_dest, self.p_dest)
        return truth, None if p is None else int(p > 0.5)


def confusion(pairs) -> dict[str, int]:
    """TP / TN / FP / FN of (truth, prediction) pairs."""
    counts = dict.fromkeys(COUNTS, 0)
    for truth, predicted in pairs:
        counts[("t" if truth == predicted else "f") + ("p" if predicted else "n")] += 1
    return counts


def confusion_counts(predictions: list[Prediction]) -> dict[str, dict[str, int]]:
    """Counts per sample, per mode and summed over both modes (the paper's figure); modes only where predicted."""
    result = {"sample": confusion(p.mode("sample") for p in predictions)}
    if predictions and predictions[0].p_targ is not None:
        for mode in MODES:
            result[mode] = confusion(p.mode(mode) for p in predictions)
        result["both modes"] = {k: result["target"][k] + result["destination"][k] for k in COUNTS}
    return result


def mean_confusion(per_seed: list[dict]) -> dict[str, dict[str, float]]:
    """The seeds' counts (``confusion_counts`` of each) averaged, rounded to one decimal."""
    if not per_seed:
        return {}
    return {
        column: {k: round(statistics.fmean(c[column][k] for c in per_seed), 1) for k in COUNTS}
        for column in per_seed[0]
    }


def welch_p_value(a: list[float], b: list[float]) -> float | None:
    """Two-sided p of Welch's t-test, or None where it is undefined (under two runs, or no spread at all).

    Why Welch's t: the runs of one model are independent trainings (a seed of one model shares nothing that pairs
    it with the same seed of another architecture), their accuracies are close to normal, and two models need not
    spread alike. With five runs a rank test cannot reach the paper's p < 0.01 unless all ten runs separate
    perfectly (Mann-Whitney's smallest two-sided p at 5 + 5 is 2 / 252 = 0.0079).
    """
    from scipy import stats

    if len(a) < 2 or len(b) < 2 or (len(set(a)) == 1 and len(set(b)) == 1):
        return None
    with warnings.catch_warnings():  # scipy calls the exact zero spread of a constant group "precision loss"
        warnings.filterwarnings("ignore", "Precision loss", RuntimeWarning)
        p = float(stats.ttest_ind(a, b, equal_var=False).pvalue)
    return None if math.isnan(p) else p


RECALL_AT = (1, 5)
RANKING_KEYS = (*(f"recall@{k}" for k in RECALL_AT), "mrr")


@dataclass(frozen=True)
class PairRank:
    """Where the best-scored true pair of one scene ranks among all M x N pairs: ``above`` pairs score higher, and
    ``tied_true`` true and ``tied_other`` other pairs share its score. Ties are broken at random: the rank is the
    expected one of that draw (the first true pair among the tied ones), so an equal score never counts in the true
    pair's favour; a model that gives every pair one score gets recall@1 = (true pairs) / (M x N)."""

    above: int
    tied_true: int = 1
    tied_other: int = 0

    def _positions(self) -> tuple[np.ndarray, np.ndarray]:
        """The ranks the true pair can take under a random order of the tied pairs, and their probabilities."""
        n, t = self.tied_true + self.tied_other, self.tied_true
        j = np.arange(1, self.tied_other + 2)  # position of the first true pair among the n tied ones
        # P(first true at j) = C(n - j, t - 1) / C(n, t) = (t / n) prod_{i < j} (n - t - i + 1) / (n - i)
        ratios = np.concatenate([[t / n], (n - t - j[:-1] + 1) / (n - j[:-1])])
        return self.above + j, np.cumprod(ratios)

    def recall_at(self, k: int) -> float:
        ranks, chances = self._positions()
        return float(chances[ranks <= k].sum())

    def reciprocal(self) -> float:
        ranks, chances = self._positions()
        return float(np.sum(chances / ranks))


def true_pair_rank(pair_probabilities: np.ndarray, true_pairs: np.ndarray) -> PairRank | None:
    """The rank of the best-scored true pair (``true_pairs``: a boolean [M, N]) with its ties; None when the scene
    has no true pair."""
    if not true_pairs.any():
        return None
    best = pair_probabilities[true_pairs].max()
    tied = pair_probabilities == best
    return PairRank(
        above=int(np.sum(pair_probabilities > best)),
        tied_true=int(np.sum(tied & true_pairs)),
        tied_other=int(np.sum(tied & ~true_pairs)),
    )


def ranking_metrics(ranks: list[PairRank | None], seconds: list[float]) -> dict:
    """recall@k and MRR (expected over random tie-breaking) over the scenes with a true pair; the scenes without one
    and the mean seconds per scene."""
    found = [r for r in ranks if r is not None]
    metrics = {f"recall@{k}": float(np.mean([r.recall_at(k) for r in found])) if found else None for k in RECALL_AT}
    return {
        **metrics,
        "mrr": float(np.mean([r.reciprocal() for r in found])) if found else None,
        "scenes": len(found),
        "scenes_without_true_pair": len(ranks) - len(found),
        "seconds_per_scene": float(np.mean(seconds)) if seconds else None,
    }
