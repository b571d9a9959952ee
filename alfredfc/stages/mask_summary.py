"""The mask methods and estimated- or detected-mask confidences of a build, over its ``pairs.jsonl`` lines
(``build``'s summary and ``stats``)."""

from __future__ import annotations

from alfredfc.dataset.format import DETECTED_MASK, ESTIMATED_MASK, REPLAY_MASK


def confidence_summary(pairs: list[dict]) -> dict:
    """Mask methods and the confidence of the masks that are not the replay's (estimated or detected) over
    ``pairs.jsonl`` lines, for ``build`` and ``stats`` (lines of an output built before confidences were recorded
    count as estimated without a score)."""
    scored = [pair for pair in pairs if pair["mask_method"] != REPLAY_MASK]
    scores = [pair["mask_confidence"] for pair in scored if "mask_confidence" in pair]
    return {
        "replay": sum(pair["mask_method"] == REPLAY_MASK for pair in pairs),
        "estimated": sum(pair["mask_method"] == ESTIMATED_MASK for pair in pairs),
        "detected": sum(pair["mask_method"] == DETECTED_MASK for pair in pairs),
        "min_confidence": min(scores) if scores else None,
        "mean_confidence": round(sum(scores) / len(scores), 4) if scores else None,
        "uncertain_kept": sum(bool(pair.get("mask_uncertain")) for pair in pairs),
    }


def format_confidence_summary(summary: dict, rejected: int | None = None) -> str:
    text = f"masks: replay {summary['replay']}, estimated {summary['estimated']}"
    if summary.get("detected"):
        text += f", detected {summary['detected']}"
    if summary["min_confidence"] is not None:
        text += (
            f" (confidence min {summary['min_confidence']:.2f}, mean {summary['mean_confidence']:.2f}; "
            f"{summary['uncertain_kept']} kept flagged mask_uncertain)"
        )
    return text + (f", {rejected} rejected as mask_uncertain" if rejected is not None else "")
