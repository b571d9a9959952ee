"""The training app: ``main(argv)`` trains one model kind on a built ALFRED-fc dataset, five seeds by default.

Per seed, ``RUN/seed-<s>/`` holds ``config.json`` (the effective recipe, dataset and vocabulary checksums),
``vocab.txt``, ``last.pt`` (model, optimiser, step, RNG, history: what a resume needs), ``best.pt`` (the model
state at the best validation accuracy), ``metrics.json`` and ``curve.png``. ``RUN/summary.json`` has the test
accuracy over seeds as mean +- std (sample std), as in the paper's Table I. Checkpoints are plain state dicts,
loaded with ``torch.load(weights_only=True)``. Accuracy is on y = y_targ AND y_dest.

Under torchrun each of the WORLD_SIZE processes trains on its slice of every step's batch through
DistributedDataParallel (gloo on CPU, nccl on cuda:LOCAL_RANK), so the averaged gradient is the one-process
batch's; every rank evaluates the whole validation split (the same model, the same numbers, no waiting), and only
rank 0 writes files.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader
from tqdm import tqdm

from alfredfc.dataset.loader import collate, identity_file, open_split, split_instructions
from alfredfc.errors import TrainError
from alfredfc.metrics import (CONFUSION_COLUMNS, SIGNIFICANCE_TEST, Prediction, confusion_counts, mean_confusion,
                              welch_p_value)
from alfredfc.model import MODEL_KINDS, ModelConfig, build_model, compute_outputs, count_parameters
from alfredfc.model.tokenizer import encode, load_tokenizer, prepare_vocabulary, sha256_of
from alfredfc.paths import RECIPES_DIR
from alfredfc.recipe import parse_value, recipe_dict
from alfredfc.recipe.flags import RecipeFlag, add_recipe_arguments, recipe_from_args
from alfredfc.recipe.train import TrainRecipe
from alfredfc.torchrun import Ranks, torchrun_ranks

DEFAULT_TRAIN_RECIPE = RECIPES_DIR / "shefu.toml"
PAPER_SEEDS = 5  # "the mean and standard deviation of the accuracy over five experimental runs"
# the flags that override one recipe key each; their values are TOML (--lr 1e-4), --vocab and --context strings
RECIPE_FLAGS = tuple(RecipeFlag(flag, key, {"type": str if flag in ("--vocab", "--context") else parse_value})
                     for flag, key in (
    ("--hidden", "model.hidden"), ("--layers", "model.layers"), ("--heads", "model.heads"),
    ("--dropout", "model.dropout"), ("--context-regions", "model.context_regions"),
    ("--max-tokens", "model.max_tokens"), ("--context", "model.context"), ("--steps", "train.steps"),
    ("--eval-every", "train.eval_every"), ("--batch-size", "train.batch_size"), ("--lr", "train.lr"),
    ("--vocab", "tokenizer.vocab"), ("--vocab-size", "tokenizer.vocab_size")))


@dataclass(frozen=True)
class TrainConfig:
    data: str
    kind: str
    seed: int
    shuffle_labels: bool  # the control: train labels permuted across samples, evaluation labels untouched
    recipe: dict  # effective recipe: [model], [train], [tokenizer]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="alfredfc train", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return parser


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", type=Path, help="a built ALFRED-fc dataset (OUT/) or an export of one (alfredfc export)")
    parser.add_argument("--run-dir", type=Path, help="where checkpoints and metrics go (default: runs/<model>)")
    parser.add_argument("--model", choices=MODEL_KINDS, default="shefu")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--seeds", type=int, default=PAPER_SEEDS,
                        help=f"number of seeds (seed, seed+1, ...); default {PAPER_SEEDS}, the paper's five runs; "
                             "--seeds 1 for a quick look")
    add_recipe_arguments(parser, DEFAULT_TRAIN_RECIPE, RECIPE_FLAGS)
    parser.add_argument("--shuffle-labels", action="store_true", help="label-shuffled control run")
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="AMP (bfloat16) on cuda")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")


def make_tokenize(tokenizer):
    return partial(encode, tokenizer)


def loader(dataset, tokenizer, batch_size: int) -> DataLoader:
    return DataLoader(dataset, batch_size=batch_size, shuffle=False, collate_fn=partial(collate, tokenize=make_tokenize(tokenizer)))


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
        predictions += [Prediction(*fields) for fields in zip(
            ids, batch.y_targ.tolist(), batch.y_dest.tolist(), batch.y.tolist(), outputs.p.tolist(),
            outputs.y_hat.tolist(), *per_mode)]
    return predictions, loss_sum / len(predictions)


def evaluate(model, dataset, tokenizer, device: torch.device, batch_size: int = 64) -> dict:
    """Accuracy on y, mean loss and the TP / TN / FP / FN counts over a split."""
    return prediction_summary(*predict(model, dataset, tokenizer, device, batch_size))


def prediction_summary(predictions: list[Prediction], loss: float) -> dict:
    correct = sum(p.y_hat == p.y for p in predictions)
    return {"accuracy": correct / len(predictions), "loss": loss, "samples": len(predictions),
            "confusion": confusion_counts(predictions)}


class ShuffledLabels(torch.utils.data.Dataset):
    """The control: each item keeps its inputs but takes the labels of a randomly chosen other item."""

    def __init__(self, dataset, seed: int):
        self.dataset = dataset
        self.source = torch.randperm(len(dataset), generator=torch.Generator().manual_seed(seed)).tolist()

    def __len__(self):
        return len(self.dataset)

    def __getitem__(self, index):
        labels = self.dataset.samples[self.source[index]]
        return dataclasses.replace(self.dataset[index], y_targ=int(labels["y_targ"]), y_dest=int(labels["y_dest"]),
                                   y=int(labels["y"]))


def batch_indices(step: int, batch_size: int, size: int, seed: int) -> list[int]:
    """The samples of a training step: consecutive slices of one seeded permutation per epoch, so the order is a
    function of (seed, step) and a resumed run sees the batches the uninterrupted one would have."""
    indices = []
    for position in range(step * batch_size, (step + 1) * batch_size):
        epoch, offset = divmod(position, size)
        order = torch.randperm(size, generator=torch.Generator().manual_seed(seed * 1_000_003 + epoch))
        indices.append(int(order[offset]))
    return indices


def write_curve(history: list[dict], path: Path) -> None:
    import matplotlib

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
    figure.savefig(path, dpi=100)
    plt.close(figure)


def without_steps(identity: dict) -> dict:
    """What must match for a resume: everything but train.steps, which a resume may raise."""
    recipe = identity["recipe"]
    return {**identity, "recipe": {**recipe, "train": {k: v for k, v in recipe["train"].items() if k != "steps"}}}


def prepare_seed_dir(config: TrainConfig, seed_dir: Path) -> tuple[dict, object]:
    """Write (or, on resume, check) config.json and vocab.txt; return the stored config and the tokenizer."""
    recipe = config.recipe
    stored_path = seed_dir / "config.json"
    data = Path(config.data)
    manifest = identity_file(data)
    identity = {
        "kind": config.kind, "seed": config.seed, "shuffle_labels": config.shuffle_labels, "recipe": recipe,
        "data": str(data.resolve()), "manifest_sha256": sha256_of(manifest) if manifest.is_file() else None,
    }
    if stored_path.is_file():
        stored = json.loads(stored_path.read_text())
        if without_steps({k: stored.get(k) for k in identity}) != without_steps(identity):
            raise TrainError(f"{stored_path}: the run there has another configuration; use another --run-dir")
        if stored["recipe"] != recipe:  # a resume may raise train.steps (other ranks read, never rewrite, it)
            stored["recipe"] = recipe
            stored_path.write_text(json.dumps(stored, indent=1))
        tokenizer = load_tokenizer(seed_dir / "vocab.txt", recipe["model"]["max_tokens"],
                                   recipe["tokenizer"]["lowercase"], stored["vocab_sha256"])
        return stored, tokenizer
    vocab_path = prepare_vocabulary(seed_dir, split_instructions(data, "train"), recipe["tokenizer"]["vocab"],
                                    recipe["tokenizer"]["vocab_size"], recipe["tokenizer"]["lowercase"])
    tokenizer = load_tokenizer(vocab_path, recipe["model"]["max_tokens"], recipe["tokenizer"]["lowercase"])
    model_config = ModelConfig.from_dict({**recipe["model"], "kind": config.kind,
                                          "vocab_size": tokenizer.get_vocab_size()})
    stored = {**identity, "model": model_config.to_dict(), "vocab_sha256": sha256_of(vocab_path)}
    stored_path.write_text(json.dumps(stored, indent=1))
    return stored, tokenizer


class TrainingObjective(nn.Module):
    """The model with its loss, so that DistributedDataParallel's forward (which arms its gradient all-reduce)
    covers the whole training step."""

    def __init__(self, model: nn.Module, lambda_targ: float, lambda_dest: float):
        super().__init__()
        self.model, self.lambda_targ, self.lambda_dest = model, lambda_targ, lambda_dest

    def forward(self, batch):
        return compute_outputs(self.model, batch, self.lambda_targ, self.lambda_dest)


def rank_slice(indices: list[int], ranks: Ranks) -> list[int]:
    """This rank's share of a step's batch; the shares of all ranks are the batch."""
    if len(indices) % ranks.world:
        raise TrainError(f"train.batch_size {len(indices)} is not a multiple of the {ranks.world} torchrun processes")
    return indices[ranks.rank::ranks.world]


def train_seed(config: TrainConfig, seed_dir: Path, device: torch.device, ranks: Ranks = Ranks()) -> dict | None:
    """Train one seed; returns its metrics (None on ranks other than 0, which write nothing)."""
    train_cfg = config.recipe["train"]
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
    parameters = count_parameters(model)
    optimizer = torch.optim.Adam(model.parameters(), lr=train_cfg["lr"], betas=(train_cfg["beta1"], train_cfg["beta2"]))
    K = model_config.context_regions
    train_set = open_split(config.data, "train", K)
    if config.shuffle_labels:
        train_set = ShuffledLabels(train_set, config.seed)
    val_set = open_split(config.data, "val", K)
    step, history = 0, []
    last_path = seed_dir / "last.pt"
    if last_path.is_file():
        state = torch.load(last_path, weights_only=True, map_location=device)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        torch.set_rng_state(state["rng"])
        step, history = int(state["step"]), list(state["history"])
    tokenize = make_tokenize(tokenizer)
    print(f"{config.kind} seed {config.seed}: {parameters:,} trainable parameters, starting at step {step}",
          file=sys.stderr)
    objective = TrainingObjective(model, train_cfg["lambda_targ"], train_cfg["lambda_dest"])
    if ranks.world > 1:
        objective = nn.parallel.DistributedDataParallel(objective,
                                                        device_ids=[device.index] if device.type == "cuda" else None)
    losses = []
    bar = tqdm(total=train_cfg["steps"], initial=step, desc=f"{config.kind} seed {config.seed}",
               disable=None if ranks.rank == 0 else True)
    while step < train_cfg["steps"]:
        model.train()
        indices = batch_indices(step, train_cfg["batch_size"], len(train_set), config.seed)
        items = [train_set[i] for i in rank_slice(indices, ranks)]
        batch = collate(items, tokenize).to(device)
        with autocast(device):
            outputs = objective(batch)
        optimizer.zero_grad(set_to_none=True)
        outputs.loss.backward()
        optimizer.step()
        losses.append(float(outputs.loss.detach()))
        step += 1
        bar.update(1)
        if step % train_cfg["eval_every"] == 0 or step == train_cfg["steps"]:
            val = evaluate(model, val_set, tokenizer, device, train_cfg["eval_batch_size"])
            best = max((h["val_accuracy"] for h in history), default=-1.0)
            history.append({"step": step, "train_loss": mean_over_ranks(sum(losses) / max(len(losses), 1), ranks),
                            "val_loss": val["loss"], "val_accuracy": val["accuracy"]})
            losses = []
            if ranks.rank == 0 and val["accuracy"] > best:
                torch.save(model.state_dict(), seed_dir / "best.pt")
            if ranks.rank == 0:
                torch.save({"model": model.state_dict(), "optimizer": optimizer.state_dict(), "step": step,
                            "rng": torch.get_rng_state(), "history": history}, last_path)
            bar.set_postfix(val_acc=f"{val['accuracy']:.3f}")
    bar.close()
    if ranks.rank != 0:
        return None
    best_entry = max(history, key=lambda h: h["val_accuracy"])  # first of equal maxima = the saved best.pt
    model.load_state_dict(torch.load(seed_dir / "best.pt", weights_only=True, map_location=device))
    test = evaluate(model, open_split(config.data, "test", K), tokenizer, device,
                    train_cfg["eval_batch_size"])
    metrics = {"model": config.kind, "seed": config.seed, "shuffle_labels": config.shuffle_labels,
               "parameters": parameters, "best_step": best_entry["step"], "val_accuracy": best_entry["val_accuracy"],
               "test_accuracy": test["accuracy"], "test_samples": test["samples"],
               "test_confusion": test["confusion"], "history": history}
    (seed_dir / "metrics.json").write_text(json.dumps(metrics, indent=1))
    write_curve(history, seed_dir / "curve.png")
    return metrics


def mean_over_ranks(value: float, ranks: Ranks) -> float:
    """The mean of ``value`` over the torchrun processes (each rank's loss is over its slice of the batch)."""
    if ranks.world == 1:
        return value
    total = torch.tensor([value], dtype=torch.float64)
    dist.all_reduce(total)  # a CPU tensor: gloo, which init_torchrun gives the group on cuda too
    return float(total) / ranks.world


def init_torchrun(device_name: str) -> tuple[Ranks, torch.device]:
    """Join the torchrun job when RANK/WORLD_SIZE are set (cuda:LOCAL_RANK on cuda), else a one-process run."""
    ranks = torchrun_ranks()
    if ranks is None:
        return Ranks(), torch.device(device_name)
    if device_name == "cuda":
        device = torch.device("cuda", ranks.local_rank)
        torch.cuda.set_device(device)
        dist.init_process_group("cpu:gloo,cuda:nccl")
    else:
        device = torch.device("cpu")
        dist.init_process_group("gloo")
    return ranks, device


def load_trained(seed_dir: Path, device: torch.device):
    """(model at its best validation step, tokenizer, stored config) of ``RUN/seed-<s>``; vocab checksum checked."""
    seed_dir = Path(seed_dir)
    stored_path = seed_dir / "config.json"
    if not stored_path.is_file():
        raise FileNotFoundError(f"{stored_path}: not found; is {seed_dir} a seed directory of a training run?")
    stored = json.loads(stored_path.read_text())
    model = build_model(ModelConfig.from_dict(stored["model"]))
    model.load_state_dict(torch.load(seed_dir / "best.pt", weights_only=True, map_location="cpu"))
    tokenizer = load_tokenizer(seed_dir / "vocab.txt", stored["model"]["max_tokens"],
                               stored["recipe"]["tokenizer"]["lowercase"], stored["vocab_sha256"])
    return model.to(device).eval(), tokenizer, stored


def seed_dirs(run: Path) -> list[Path]:
    """The seed directories of a run directory, or ``run`` itself when it is one."""
    run = Path(run)
    if (run / "config.json").is_file():
        return [run]
    found = sorted(p for p in run.glob("seed-*") if (p / "config.json").is_file())
    if not found:
        raise FileNotFoundError(f"{run}: no seed-*/config.json; not a training run directory")
    return found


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


def main(argv: list[str] | None = None) -> int:
    return run(build_parser().parse_args(argv))


def run(args: argparse.Namespace) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.device == "cuda" and not torch.cuda.is_available():
        raise TrainError("--device cuda: no CUDA device is available")
    recipe = recipe_dict(recipe_from_args(args, TrainRecipe, RECIPE_FLAGS))
    run_dir = args.run_dir or Path("runs") / args.model
    ranks, device = init_torchrun(args.device)
    try:
        runs = [train_seed(TrainConfig(str(args.data), args.model, seed, args.shuffle_labels, recipe),
                           run_dir / f"seed-{seed}", device, ranks)
                for seed in range(args.seed, args.seed + args.seeds)]
        if ranks.world > 1:
            dist.barrier()  # rank 0 tests and writes last: a rank leaving gloo early aborts its process
    finally:
        if ranks.world > 1:
            dist.destroy_process_group()
    if ranks.rank != 0:
        return 0
    summary = summarise(args.model, runs)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    print(format_summary(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
