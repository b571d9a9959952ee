"""Score a split with a model: every sample's prediction, the mean loss, accuracy and TP / TN / FP / FN."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from alfredfc.alfred.manifest import task_type_of
from alfredfc.export.layout import is_export
from alfredfc.metrics import Prediction, confusion_counts
from alfredfc.model.objective import compute_outputs
from alfredfc.model.tokenizer import encode
from alfredfc.rank import rank_split
from alfredfc.training.data import collate, open_split


def make_tokenize(tokenizer):
    return partial(encode, tokenizer)


def loader(dataset, tokenizer, batch_size: int) -> DataLoader:
    return DataLoader(
        dataset, batch_size=batch_size, shuffle=False, collate_fn=partial(collate, tokenize=make_tokenize(tokenizer))
    )


def autocast(device: torch.device):
    return torch.autocast("cuda", dtype=torch.bfloat16, enabled=device.type == "cuda")


@torch.no_grad()
def predict(model, dataset, tokenizer, device: torch.device, batch_size: int = 64) -> tuple[list[Prediction], float]:
    """Every sample's prediction over a split and the mean loss (the model is left in eval mode)."""
    model.eval()
    predictions, loss_sum = [], 0.0
    for batch in loader(dataset, tokenizer, batch_size):
        batch = batch.to(device)
        with autocast(device):
            outputs = compute_outputs(model, batch)
        loss_sum += float(outputs.loss) * len(batch.y)
        size = len(batch.y)
        ids = [dataset.samples[i]["sample_id"] for i in range(len(predictions), len(predictions) + size)]
        per_mode = [[None] * size] * 2 if outputs.p_targ is None else [outputs.p_targ.tolist(), outputs.p_dest.tolist()]
        predictions += [
            Prediction(*fields)
            for fields in zip(
                ids,
                batch.y_targ.tolist(),
                batch.y_dest.tolist(),
                batch.y.tolist(),
                outputs.p.tolist(),
                outputs.y_hat.tolist(),
                *per_mode,
            )
        ]
    return predictions, loss_sum / len(predictions)


def evaluate(model, dataset, tokenizer, device: torch.device, batch_size: int = 64) -> dict:
    """Accuracy on y, mean loss, the TP / TN / FP / FN counts and the accuracy per task type and per sample kind
    (positive, or which negative: what a blind control solves shows there) over a split."""
    predictions, loss = predict(model, dataset, tokenizer, device, batch_size)
    return split_summary(predictions, loss, dataset.samples)


def split_summary(predictions: list[Prediction], loss: float, samples) -> dict:
    return {
        **prediction_summary(predictions, loss),
        "per_task_type": accuracy_per(predictions, samples, lambda sample: task_type_of(sample["episode"])),
        "per_negative_kind": accuracy_per(predictions, samples, lambda sample: sample["negative_kind"]),
    }


@dataclass(frozen=True)
class SplitResult:
    """A trained model on one split: every prediction, their summary (``evaluate``'s) and the ranking evaluation
    (None on an export, which has no pairs to rank)."""

    predictions: list[Prediction]
    summary: dict
    ranking: dict | None


def evaluate_split(model, tokenizer, data: Path, split: str, device: torch.device, batch_size: int = 64) -> SplitResult:
    """The end-of-run evaluation, one for ``train`` (its test split) and ``evaluate`` (any split)."""
    dataset = open_split(data, split, model.config.context_regions)
    predictions, loss = predict(model, dataset, tokenizer, device, batch_size)
    ranking = None if is_export(data) else rank_split(model, tokenizer, data, split, device)
    return SplitResult(predictions, split_summary(predictions, loss, dataset.samples), ranking)


def prediction_summary(predictions: list[Prediction], loss: float) -> dict:
    correct = sum(p.y_hat == p.y for p in predictions)
    return {
        "accuracy": correct / len(predictions),
        "loss": loss,
        "samples": len(predictions),
        "confusion": confusion_counts(predictions),
    }


def accuracy_per(predictions: list[Prediction], samples, group_of) -> dict[str, dict]:
    """Accuracy and sample count per group (``group_of(sample)``: the ALFRED task type of its image pair, which
    ALFRED-fc+ mixes six of, or its negative kind), ``samples`` in prediction order."""
    counts: dict[str, list[int]] = {}
    for prediction, sample in zip(predictions, samples, strict=True):
        right_total = counts.setdefault(group_of(sample), [0, 0])
        right_total[0] += prediction.y_hat == prediction.y
        right_total[1] += 1
    return {t: {"accuracy": right / total, "samples": total} for t, (right, total) in sorted(counts.items())}
