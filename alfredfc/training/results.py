"""A run's result over seeds (``RUN/summary.json``: mean +- sample std, as in the paper's Table I) and the table
that compares runs (``alfredfc compare``)."""

from __future__ import annotations

import statistics

from alfredfc.metrics import CONFUSION_COLUMNS, SIGNIFICANCE_TEST, mean_confusion, welch_p_value


def comparison_table(summaries: list[dict]) -> str:
    """The models side by side, like the paper's Table I, each tested against the first; then the TP / TN / FP / FN
    counts per mode and per sample (mean over seeds)."""
    reference = summaries[0]
    lines = [f"{'model':<28} {'seeds':>5} {'params':>12} {'val acc [%]':>14} {'test acc [%]':>14}   "
             f"p vs {run_name(reference)}"]
    for s in summaries:
        p = welch_p_value(reference["test_accuracy"], s["test_accuracy"]) if s is not reference else None
        p_text = "-" if s is reference else "n/a (needs 2+ seeds and some spread)" if p is None else f"{p:.2g}"
        lines.append(f"{run_name(s):<28} {len(s['seeds']):>5} {s['parameters']:>12,} "
                     f"{100 * s['val_accuracy_mean']:>7.1f} +- {100 * s['val_accuracy_std']:<4.1f}"
                     f"{100 * s['test_accuracy_mean']:>7.1f} +- {100 * s['test_accuracy_std']:<4.1f}   {p_text}")
    lines += [f"p: {SIGNIFICANCE_TEST} against the first run", "",
              f"{'test TP/TN/FP/FN, mean over seeds':<40} " + "   ".join(f"{c:<22}" for c in CONFUSION_COLUMNS)]
    for s in summaries:
        counts = mean_confusion(s.get("test_confusion", []))
        cells = ["/".join(f"{v:g}" for v in counts[c].values()) if c in counts else "-" for c in CONFUSION_COLUMNS]
        lines.append(f"{run_name(s):<40} " + "   ".join(f"{c:<22}" for c in cells))
    return "\n".join(lines)


def run_name(summary: dict) -> str:
    return summary["model"] + (" (shuffled)" if summary["shuffle_labels"] else "")


def mean_std(values: list[float]) -> tuple[float, float]:
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else 0.0


def summarise(kind: str, runs: list[dict]) -> dict:
    test_mean, test_std = mean_std([r["test_accuracy"] for r in runs])
    val_mean, val_std = mean_std([r["val_accuracy"] for r in runs])
    return {"model": kind, "seeds": [r["seed"] for r in runs], "shuffle_labels": runs[0]["shuffle_labels"],
            "parameters": runs[0]["parameters"], "test_accuracy_mean": test_mean, "test_accuracy_std": test_std,
            "val_accuracy_mean": val_mean, "val_accuracy_std": val_std,
            "test_accuracy": [r["test_accuracy"] for r in runs], "test_confusion": [r["test_confusion"] for r in runs]}


def format_summary(summary: dict) -> str:
    control = " (label-shuffled control)" if summary["shuffle_labels"] else ""
    return (f"{summary['model']}{control} ({summary['parameters']:,} trainable parameters): test accuracy {100 * summary['test_accuracy_mean']:.1f} +- "
            f"{100 * summary['test_accuracy_std']:.1f} % over seeds {summary['seeds']} "
            f"(val {100 * summary['val_accuracy_mean']:.1f} +- {100 * summary['val_accuracy_std']:.1f} %)")
