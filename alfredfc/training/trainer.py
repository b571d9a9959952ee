"""The trainer: one model kind on a built ALFRED-fc dataset, one seed after another (files: alfredfc.training.runs).

Accuracy is on y = y_targ AND y_dest. Under torchrun (alfredfc.training.distributed) every rank evaluates the whole
validation split (the same model, the same numbers, no waiting), and only rank 0 writes files.
"""

from __future__ import annotations

import dataclasses
import io
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.distributed as dist
from torch import nn
from tqdm import tqdm

from alfredfc.checkpoint import read_state_dict, resume, save_atomic, save_checkpoint
from alfredfc.dataset.io import write_bytes_atomic, write_text_atomic
from alfredfc.errors import TrainError
from alfredfc.model.config import ModelConfig
from alfredfc.model.models import build_model, count_parameters
from alfredfc.model.objective import compute_outputs
from alfredfc.torchrun import Ranks
from alfredfc.training.data import collate, open_split
from alfredfc.training.distributed import init_torchrun, mean_over_ranks, rank_slice
from alfredfc.training.predict import autocast, evaluate, evaluate_split, make_tokenize
from alfredfc.training.results import summarise
from alfredfc.training.runs import TrainConfig, prepare_seed_dir


class ShuffledLabels(torch.utils.data.Dataset):
    """The control: each item keeps its inputs but takes the labels of a randomly chosen other item."""

    def __init__(self, dataset, seed: int):
        self.dataset = dataset
        self.source = torch.randperm(len(dataset), generator=torch.Generator().manual_seed(seed)).tolist()

    def __len__(self):
        return len(self.dataset)

    def __getitem__(self, index):
        labels = self.dataset.samples[self.source[index]]
        return dataclasses.replace(
            self.dataset[index], y_targ=int(labels["y_targ"]), y_dest=int(labels["y_dest"]), y=int(labels["y"])
        )


def batch_indices(step: int, batch_size: int, size: int, seed: int) -> list[int]:
    """The samples of a training step: consecutive slices of one seeded permutation per epoch, so the order is a
    function of (seed, step) and a resumed run sees the batches the uninterrupted one would have."""
    indices = []
    for position in range(step * batch_size, (step + 1) * batch_size):
        epoch, offset = divmod(position, size)
        order = torch.randperm(size, generator=torch.Generator().manual_seed(seed * 1_000_003 + epoch))
        indices.append(int(order[offset]))
    return indices


def write_curve(history: list[dict], path: Path) -> bool:
    """The training curve as a PNG; False (nothing written) without matplotlib, the optional ``plot`` extra, so a
    run of a plain install still ends with its checkpoints and metrics."""
    try:
        import matplotlib
    except ImportError:
        print(f"{path.name} not drawn: it needs matplotlib (pip install 'alfredfc[plot]')", file=sys.stderr)
        return False
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [h["step"] for h in history]
    figure, loss_axis = plt.subplots(figsize=(6, 4))
    loss_axis.plot(steps, [h["train_loss"] for h in history], "o-", label="train loss")
    loss_axis.plot(steps, [h["val_loss"] for h in history], "s-", label="val loss")
    loss_axis.set_xlabel("step")
    loss_axis.set_ylabel("loss")
    accuracy_axis = loss_axis.twinx()
    accuracy_axis.plot(steps, [h["val_accuracy"] for h in history], "^-", color="tab:green", label="val accuracy")
    accuracy_axis.set_ylabel("val accuracy")
    figure.legend(loc="upper right")
    figure.tight_layout()
    image = io.BytesIO()
    figure.savefig(image, format="png", dpi=100)
    plt.close(figure)
    write_bytes_atomic(path, image.getvalue())
    return True


class TrainingObjective(nn.Module):
    """The model with its loss, so that DistributedDataParallel's forward (which arms its gradient all-reduce)
    covers the whole training step."""

    def __init__(self, model: nn.Module, lambda_targ: float, lambda_dest: float):
        super().__init__()
        self.model, self.lambda_targ, self.lambda_dest = model, lambda_targ, lambda_dest

    def forward(self, batch):
        return compute_outputs(self.model, batch, self.lambda_targ, self.lambda_dest)


@dataclass
class _SeedRun:
    """What one seed's training holds between its phases; ``step`` and ``history`` grow as it trains."""

    config: TrainConfig
    seed_dir: Path
    device: torch.device
    ranks: Ranks
    model_config: ModelConfig
    tokenizer: object
    model: nn.Module
    optimizer: torch.optim.Optimizer
    step: int
    history: list[dict]


def train_seed(config: TrainConfig, seed_dir: Path, device: torch.device, ranks: Ranks = Ranks()) -> dict | None:
    """Train one seed; returns its metrics (None on ranks other than 0, which write nothing)."""
    run = _start_seed(config, seed_dir, device, ranks)
    _train_steps(run)
    if ranks.rank != 0:
        return None
    return _finish_seed(run)


def _start_seed(config: TrainConfig, seed_dir: Path, device: torch.device, ranks: Ranks) -> _SeedRun:
    """The seed's files (rank 0 writes config.json and vocab.txt first), the seeded model and optimiser, and the
    resume from ``last.pt`` where there is one."""
    if ranks.rank == 0:
        seed_dir.mkdir(parents=True, exist_ok=True)
        stored, tokenizer = prepare_seed_dir(config, seed_dir)
    if ranks.world > 1:
        dist.barrier()  # config.json and vocab.txt are written
    if ranks.rank != 0:
        stored, tokenizer = prepare_seed_dir(config, seed_dir)
    model_config = ModelConfig.from_dict(stored["model"])
    torch.manual_seed(config.seed)
    model = build_model(model_config).to(device)
    train_cfg = config.recipe.train
    optimizer = torch.optim.Adam(model.parameters(), lr=train_cfg.lr, betas=(train_cfg.beta1, train_cfg.beta2))
    run = _SeedRun(config, seed_dir, device, ranks, model_config, tokenizer, model, optimizer, 0, [])
    state = resume(seed_dir / "last.pt", model, optimizer, TrainError, "rng")
    if state is not None:
        run.step, run.history = int(state["step"]), list(state["history"])
    print(
        f"{config.kind} seed {config.seed}: {count_parameters(model):,} trainable parameters, starting at step "
        f"{run.step}",
        file=sys.stderr,
    )
    return run


def _train_steps(run: _SeedRun) -> None:
    """The step loop from ``run.step``: one batch a step, the validation, best.pt and last.pt every eval_every."""
    config, train_cfg, ranks = run.config, run.config.recipe.train, run.ranks
    K = run.model_config.context_regions
    train_set = open_split(config.data, "train", K)
    if config.shuffle_labels:
        train_set = ShuffledLabels(train_set, config.seed)
    val_set = open_split(config.data, "val", K)
    tokenize = make_tokenize(run.tokenizer)
    objective = TrainingObjective(run.model, train_cfg.lambda_targ, train_cfg.lambda_dest)
    if ranks.world > 1:
        device_ids = [run.device.index] if run.device.type == "cuda" else None
        objective = nn.parallel.DistributedDataParallel(objective, device_ids=device_ids)
    losses = []
    bar = tqdm(
        total=train_cfg.steps,
        initial=run.step,
        desc=f"{config.kind} seed {config.seed}",
        disable=None if ranks.rank == 0 else True,
    )
    while run.step < train_cfg.steps:
        run.model.train()
        indices = batch_indices(run.step, train_cfg.batch_size, len(train_set), config.seed)
        batch = collate([train_set[i] for i in rank_slice(indices, ranks)], tokenize).to(run.device)
        with autocast(run.device):
            outputs = objective(batch)
        run.optimizer.zero_grad(set_to_none=True)
        outputs.loss.backward()
        run.optimizer.step()
        losses.append(float(outputs.loss.detach()))
        run.step += 1
        bar.update(1)
        if run.step % train_cfg.eval_every == 0 or run.step == train_cfg.steps:
            val_accuracy = _validate(run, val_set, mean_over_ranks(sum(losses) / max(len(losses), 1), ranks))
            losses = []
            bar.set_postfix(val_acc=f"{val_accuracy:.3f}")
    bar.close()


def _validate(run: _SeedRun, val_set, train_loss: float) -> float:
    """Score the validation split, append to the history, save best.pt (a new best) and last.pt (rank 0)."""
    val = evaluate(run.model, val_set, run.tokenizer, run.device, run.config.recipe.train.eval_batch_size)
    best = max((h["val_accuracy"] for h in run.history), default=-1.0)
    run.history.append(
        {"step": run.step, "train_loss": train_loss, "val_loss": val["loss"], "val_accuracy": val["accuracy"]}
    )
    if run.ranks.rank == 0 and val["accuracy"] > best:
        save_atomic(run.model.state_dict(), run.seed_dir / "best.pt")
    if run.ranks.rank == 0:
        save_checkpoint(
            run.seed_dir / "last.pt", run.model, run.optimizer, run.step, rng=torch.get_rng_state(), history=run.history
        )
    return val["accuracy"]


def _finish_seed(run: _SeedRun) -> dict:
    """The best checkpoint on the test split (``evaluate_split``), metrics.json and curve.png."""
    config, history = run.config, run.history
    best_entry = max(history, key=lambda h: h["val_accuracy"])  # first of equal maxima = the saved best.pt
    run.model.load_state_dict(read_state_dict(run.seed_dir / "best.pt", TrainError))
    test = evaluate_split(
        run.model, run.tokenizer, config.data, "test", run.device, config.recipe.train.eval_batch_size
    )
    summary = test.summary
    metrics = {
        "model": config.kind,
        "seed": config.seed,
        "shuffle_labels": config.shuffle_labels,
        "blind": run.model_config.blind,
        "parameters": count_parameters(run.model),
        "best_step": best_entry["step"],
        "val_accuracy": best_entry["val_accuracy"],
        "test_accuracy": summary["accuracy"],
        "test_samples": summary["samples"],
        "test_confusion": summary["confusion"],
        "test_per_task_type": summary["per_task_type"],
        "test_per_negative_kind": summary["per_negative_kind"],
        "test_ranking": test.ranking,
        "history": history,
    }
    write_text_atomic(run.seed_dir / "metrics.json", json.dumps(metrics, indent=1))
    write_curve(history, run.seed_dir / "curve.png")
    return metrics


def train_run(configs: list[TrainConfig], run_dir: Path, device_name: str) -> dict | None:
    """Train each seed's config into ``run_dir/seed-<s>`` (under torchrun: every rank) and write
    ``run_dir/summary.json``; returns that summary (None on ranks other than 0)."""
    if device_name == "cuda" and not torch.cuda.is_available():
        raise TrainError("--device cuda: no CUDA device is available")
    ranks, device = init_torchrun(device_name)
    try:
        runs = [train_seed(config, run_dir / f"seed-{config.seed}", device, ranks) for config in configs]
        if ranks.world > 1:
            dist.barrier()  # rank 0 tests and writes last: a rank leaving gloo early aborts its process
    finally:
        if ranks.world > 1:
            dist.destroy_process_group()
    if ranks.rank != 0:
        return None
    summary = summarise(configs[0].kind, runs)
    write_text_atomic(run_dir / "summary.json", json.dumps(summary, indent=1))
    return summary
