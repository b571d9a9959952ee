"""A run's result over seeds (``RUN/summary.json``: mean +- sample std, as in the paper's Table I) and the table
that compares runs (``alfredfc compare``)."""

from __future__ import annotations

import statistics

from alfredfc.metrics import CONFUSION_COLUMNS, RANKING_KEYS, SIGNIFICANCE_TEST, mean_confusion, welch_p_value


def comparison_table(summaries: list[dict]) -> str:
    """The models side by side, like the paper's Table I, each tested against the first, with the test ranking
    beside the accuracy (recall@1, recall@5, MRR of a true pair, ms per scene); then the TP / TN / FP / FN counts
    per mode and per sample (mean over seeds)."""
    reference = summaries[0]
    lines = [
        (
            f"{'model':<28} {'seeds':>5} {'params':>12} {'val acc [%]':>14} {'test acc [%]':>14} "
            f"{'R@1 [%]':>14} {'R@5 [%]':>14} {'MRR':>14} {'ms/scene':>9}   p vs {run_name(reference)}"
        )
    ]
    for s in summaries:
        p = welch_p_value(reference["test_accuracy"], s["test_accuracy"]) if s is not reference else None
        p_text = "-" if s is reference else "n/a (needs 2+ seeds and some spread)" if p is None else f"{p:.2g}"
        lines.append(
            f"{run_name(s):<28} {len(s['seeds']):>5} {s['parameters']:>12,} "
            f"{100 * s['val_accuracy_mean']:>7.1f} +- {100 * s['val_accuracy_std']:<4.1f}"
            f"{100 * s['test_accuracy_mean']:>7.1f} +- {100 * s['test_accuracy_std']:<4.1f}"
            f"{ranking_cells(s.get('test_ranking') or [])}   {p_text}"
        )
    lines += [
        (
            f"p: {SIGNIFICANCE_TEST} against the first run; R@k, MRR: rank of the best-scored true pair (both "
            f"candidates at IoU >= 0.7) among all M x N candidate pairs of each test instruction's image pair"
        ),
        "",
        f"{'test TP/TN/FP/FN, mean over seeds':<40} " + "   ".join(f"{c:<22}" for c in CONFUSION_COLUMNS),
    ]
    for s in summaries:
        counts = mean_confusion(s.get("test_confusion", []))
        cells = ["/".join(f"{v:g}" for v in counts[c].values()) if c in counts else "-" for c in CONFUSION_COLUMNS]
        lines.append(f"{run_name(s):<40} " + "   ".join(f"{c:<22}" for c in cells))
    return "\n".join(lines + per_task_type_table(summaries))


def per_task_type_table(summaries: list[dict]) -> list[str]:
    """Test accuracy per ALFRED task type (mean over seeds; the type's test samples): ALFRED-fc+ has six. A run
    trained before the per-type figures were recorded shows '-'."""
    types = sorted({t for s in summaries for seed in s.get("test_per_task_type", []) for t in seed})
    if not types:
        return []
    lines = ["", "test acc [%] per task type, mean over seeds (test samples of the type)"]
    for t in types:
        cells = []
        for s in summaries:
            seeds = [seed[t] for seed in s.get("test_per_task_type", []) if t in seed]
            cells.append(
                f"{run_name(s)} {100 * statistics.fmean(v['accuracy'] for v in seeds):.1f} ({seeds[0]['samples']})"
                if seeds
                else f"{run_name(s)} -"
            )
        lines.append(f"  {t:<36} " + "   ".join(cells))
    return lines


def ranking_summary(per_seed: list[dict | None]) -> dict[str, tuple[float, float]] | None:
    """recall@1, recall@5, MRR and seconds per scene of the seeds' test rankings: (mean, std) each; None when a
    seed has none (a run on an export, or one trained before the ranking evaluation)."""
    if not per_seed or any(r is None or r["mrr"] is None for r in per_seed):
        return None
    return {key: mean_std([r[key] for r in per_seed]) for key in (*RANKING_KEYS, "seconds_per_scene")}


def format_ranking(per_seed: list[dict | None]) -> str:
    """The ranking of a run's seeds in one line (mean +- std over seeds)."""
    summary = ranking_summary(per_seed)
    if summary is None:
        return "ranking: n/a (some seed has none: no scene with a true pair, an export, or a run from before it)"
    scenes = per_seed[0]["scenes"]
    return (
        "ranking over all M x N candidate pairs: "
        + ", ".join(
            f"{key} {100 * mean:.1f} +- {100 * std:.1f} %" if key != "mrr" else f"MRR {mean:.3f} +- {std:.3f}"
            for key, (mean, std) in ((k, summary[k]) for k in RANKING_KEYS)
        )
        + f"; {1000 * summary['seconds_per_scene'][0]:.1f} ms per scene; {scenes} scenes with a true pair "
        f"({per_seed[0]['scenes_without_true_pair']} without)"
    )


def ranking_cells(per_seed: list[dict | None]) -> str:
    summary = ranking_summary(per_seed)
    if summary is None:
        return f"{'-':>15}{'-':>15}{'-':>15}{'-':>10}"
    cells = "".join(f"{100 * summary[k][0]:>8.1f} +- {100 * summary[k][1]:<4.1f}" for k in RANKING_KEYS[:2])
    mean, std = summary["mrr"]
    return cells + f"{mean:>8.3f} +- {std:<4.3f}{1000 * summary['seconds_per_scene'][0]:>9.1f}"


def run_name(summary: dict) -> str:
    """The model, and the control it is (label-shuffled, blind); a summary from before blind runs is not blind."""
    blind = summary.get("blind", "none")
    return (
        summary["model"]
        + (" (shuffled)" if summary["shuffle_labels"] else "")
        + (f" (blind: {blind})" if blind != "none" else "")
    )


def mean_std(values: list[float]) -> tuple[float, float]:
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else 0.0


def summarise(kind: str, runs: list[dict]) -> dict:
    test_mean, test_std = mean_std([r["test_accuracy"] for r in runs])
    val_mean, val_std = mean_std([r["val_accuracy"] for r in runs])
    return {
        "model": kind,
        "seeds": [r["seed"] for r in runs],
        "shuffle_labels": runs[0]["shuffle_labels"],
        "blind": runs[0].get("blind", "none"),
        "parameters": runs[0]["parameters"],
        "test_accuracy_mean": test_mean,
        "test_accuracy_std": test_std,
        "val_accuracy_mean": val_mean,
        "val_accuracy_std": val_std,
        "test_accuracy": [r["test_accuracy"] for r in runs],
        "test_confusion": [r["test_confusion"] for r in runs],
        "test_ranking": [r.get("test_ranking") for r in runs],
        "test_per_task_type": [r.get("test_per_task_type", {}) for r in runs],
    }


def format_summary(summary: dict) -> str:
    control = " (label-shuffled control)" if summary["shuffle_labels"] else ""
    if summary.get("blind", "none") != "none":
        control += f" (blind control: region {summary['blind']} zeroed)"
    return (
        f"{summary['model']}{control} ({summary['parameters']:,} trainable parameters): "
        f"test accuracy {100 * summary['test_accuracy_mean']:.1f} +- "
        f"{100 * summary['test_accuracy_std']:.1f} % over seeds {summary['seeds']} "
        f"(val {100 * summary['val_accuracy_mean']:.1f} +- {100 * summary['val_accuracy_std']:.1f} %)"
    )
