"""``alfredfc detector train``: fine-tune (or train from scratch) a Faster R-CNN v1 on ALFRED's types.

Output folder: ``detector.pth`` (a plain state dict, what ``--detector-weights`` reads), ``detector.classes.txt``
(``__background__`` + ALFRED's types, what ``--detector-classes`` reads; the build finds it beside the weights),
``recipe.json`` (the effective recipe and the start weights), ``log.jsonl`` (losses per step) and, while training,
``checkpoint.pt`` (model, optimizer, step and both RNG states, all tensors or plain numbers: loadable with
``weights_only=True``). Rerunning with the same recipe resumes from the checkpoint, or returns at once when done.

Batches are drawn with replacement from a seeded generator, so a resumed run draws the batches an uninterrupted run
would have. Fine-tuning from given weights keeps BatchNorm frozen (small batches would ruin its statistics) and
re-initialises the class predictor when the weights have another class count (COCO's 91, say).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from alfredfc.alfred.types import ALFRED_TYPES
from alfredfc.checkpoint import read_state_dict, resume, save_atomic, save_checkpoint
from alfredfc.dataset.io import blocking_file, sha256_file, write_json_atomic, write_text_atomic
from alfredfc.detector.dataset import detection_frames, frame_targets, usable_scans
from alfredfc.detector.model import detector_model
from alfredfc.errors import DetectorTrainError, DetectorWeightsError
from alfredfc.recipe import recipe_dict
from alfredfc.recipe.classes import save_class_names
from alfredfc.recipe.detector import DetectorConfig, DetectorTrainConfig, DetectorTrainRecipe
from alfredfc.recipe.published import BACKGROUND

WEIGHTS_FILE = "detector.pth"
CLASSES_FILE = "detector.classes.txt"
RECIPE_FILE = "recipe.json"
CHECKPOINT_FILE = "checkpoint.pt"
LOG_FILE = "log.jsonl"
PREDICTOR_PREFIX = "roi_heads.box_predictor."


@dataclass(frozen=True)
class TrainRequest:
    alfred_root: Path
    out: Path
    recipe: DetectorTrainRecipe  # recipes/detector.toml, overrides applied
    weights: Path | None = None  # start weights (a FasterRCNN state dict of the same backbone); None: from scratch
    force: bool = False  # discard an earlier run of another recipe in ``out``
    progress: bool = True


@dataclass(frozen=True)
class TrainSummary:
    out: Path
    weights: Path
    classes: Path
    frames: int
    steps: int
    resumed_at: int  # step the run started from (0: fresh; == steps: already finished)
    first_loss: float  # mean total loss of the first logged steps (10, or half the log when shorter)
    last_loss: float  # mean total loss of the last logged steps (as many)
    seconds: float


def class_names() -> tuple[str, ...]:
    return (BACKGROUND, *ALFRED_TYPES)


def train_detector(request: TrainRequest) -> TrainSummary:
    started = time.perf_counter()
    out, recipe = Path(request.out), request.recipe
    _prepare_out(out, _stamp(request), request.force)
    data = recipe.data
    frames = detection_frames(usable_scans(request.alfred_root, data.alfred_splits, data.task_types), data.frame_stride)
    names = class_names()
    save_class_names(out / CLASSES_FILE, names)
    iterations = recipe.train.iterations
    if (out / WEIGHTS_FILE).is_file() and not (out / CHECKPOINT_FILE).exists():
        return _summary(out, len(frames), iterations, iterations, started)
    device = torch.device(recipe.train.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise DetectorTrainError(f"train.device {recipe.train.device!r} asked for, but torch sees no CUDA device")
    torch.manual_seed(recipe.seed)
    model = _start_model(recipe, len(names), request.weights).to(device)
    optimizer = make_optimizer([p for p in model.parameters() if p.requires_grad], recipe.train)
    order = torch.Generator().manual_seed(recipe.seed)
    checkpoint = resume(out / CHECKPOINT_FILE, model, optimizer, DetectorTrainError, "torch_rng", {"order_rng": order})
    resumed_at = int(checkpoint["step"]) if checkpoint is not None else 0
    _truncate_log(out, resumed_at)
    model.train()
    if request.weights is not None:
        _freeze_batch_norm(model)
    step = _train_steps(model, optimizer, order, _TrainData(frames, names, device), recipe, resumed_at, request)
    save_atomic({k: v.detach().cpu() for k, v in model.state_dict().items()}, out / WEIGHTS_FILE)
    (out / CHECKPOINT_FILE).unlink()
    return _summary(out, len(frames), step, resumed_at, started)


@dataclass(frozen=True)
class _TrainData:
    frames: list
    names: tuple[str, ...]
    device: torch.device


def _stamp(request: TrainRequest) -> dict:
    """What makes a run the same run: a rerun with this stamp resumes, another needs --force."""
    return {
        "recipe": recipe_dict(request.recipe),
        "alfred_root": str(Path(request.alfred_root).resolve()),
        "start_weights": str(request.weights) if request.weights else None,
        "start_weights_sha256": sha256_file(request.weights) if request.weights else None,
        "freeze_batch_norm": request.weights is not None,
    }


def _start_model(recipe: DetectorTrainRecipe, num_classes: int, weights: Path | None) -> torch.nn.Module:
    """The build's detector of these weights ([model] given), from the start weights (BatchNorm frozen) or none."""
    architecture = DetectorConfig(**asdict(recipe.model))
    model = detector_model(
        recipe.model.backbone,
        num_classes,
        **architecture.fasterrcnn_options(),
        box_batch_size_per_image=recipe.train.box_batch_size_per_image,
        rpn_post_nms_top_n_train=recipe.train.rpn_post_nms_top_n_train,
    )
    if weights is not None:
        load_start_weights(model, Path(weights))
        _freeze_batch_norm(model)
    return model


def _train_steps(model, optimizer, order, data: _TrainData, recipe: DetectorTrainRecipe, step: int, request) -> int:
    """The step loop from ``step``: a seeded batch, the loss logged per step, a checkpoint every checkpoint_every."""
    train, out = recipe.train, Path(request.out)
    bar = tqdm(total=train.iterations, initial=step, desc="detector train", unit="step", disable=not request.progress)
    with open(out / LOG_FILE, "a", encoding="utf-8") as log:
        while step < train.iterations:
            rate = learning_rate(step, train.iterations, float(train.learning_rate), train.warmup_iterations)
            for group in optimizer.param_groups:
                group["lr"] = rate
            values = _step(model, optimizer, order, data, recipe, step)
            step += 1
            entry = {"step": step, "lr": rate, "loss": sum(values.values()), **values}
            log.write(json.dumps(entry) + "\n")
            log.flush()
            bar.update(1)
            bar.set_postfix(loss=f"{entry['loss']:.3f}")
            if step % train.checkpoint_every == 0 or step == train.iterations:
                save_checkpoint(
                    out / CHECKPOINT_FILE,
                    model,
                    optimizer,
                    torch.tensor(step),
                    torch_rng=torch.get_rng_state(),
                    order_rng=order.get_state(),
                )
    bar.close()
    return step


def _step(model, optimizer, order, data: _TrainData, recipe: DetectorTrainRecipe, step: int) -> dict[str, float]:
    """One optimiser step on a batch drawn (with flips) from ``order``; its losses by name."""
    batch_size, flip = recipe.train.batch_size, recipe.train.horizontal_flip
    picks = torch.randint(len(data.frames), (batch_size,), generator=order).tolist()
    flips = (torch.rand(batch_size, generator=order) < 0.5).tolist() if flip else [False] * batch_size
    targets = [frame_targets(data.frames[i], data.names, recipe.data.min_area) for i in picks]
    images, targets = _batch(targets, flips, data.device)
    losses = model(images, targets)
    total = sum(losses.values())
    values = {k: float(v.detach()) for k, v in losses.items()}
    if not torch.isfinite(total):
        raise DetectorTrainError(f"step {step}: the loss is {values}; lower train.learning_rate")
    optimizer.zero_grad(set_to_none=True)
    total.backward()
    optimizer.step()
    return values


def _summary(out: Path, frames: int, steps: int, resumed_at: int, started: float) -> TrainSummary:
    return TrainSummary(
        out,
        out / WEIGHTS_FILE,
        out / CLASSES_FILE,
        frames,
        steps,
        resumed_at,
        *_loss_ends(out),
        time.perf_counter() - started,
    )


def make_optimizer(parameters: list[torch.nn.Parameter], train: DetectorTrainConfig) -> torch.optim.Optimizer:
    """``train.optimizer``: "sgd" (with ``momentum``; fine-tuning) or "adamw" (from scratch in few steps: the demo)."""
    rate, decay = float(train.learning_rate), float(train.weight_decay)
    if train.optimizer == "sgd":
        return torch.optim.SGD(parameters, lr=rate, momentum=float(train.momentum), weight_decay=decay)
    return torch.optim.AdamW(parameters, lr=rate, weight_decay=decay)


def learning_rate(step: int, iterations: int, base: float, warmup: int) -> float:
    """Linear warm-up over ``warmup`` steps, then a cosine decay to zero at ``iterations``."""
    ramp = min(1.0, (step + 1) / warmup) if warmup > 0 else 1.0
    return base * ramp * 0.5 * (1.0 + math.cos(math.pi * step / iterations))


def load_start_weights(model: torch.nn.Module, path: Path) -> list[str]:
    """Load a state dict into ``model``; the class predictor may differ in size (it is then left as initialised).

    Returns the names of the tensors not taken from the file.
    """
    if not path.is_file():
        raise DetectorWeightsError(f"{path}: start weights file not found")
    state = read_state_dict(path, DetectorWeightsError)
    own = model.state_dict()
    taken = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
    skipped = sorted(set(own) - set(taken))
    foreign = sorted(set(state) - set(own))
    wrong = [k for k in skipped if not k.startswith(PREDICTOR_PREFIX)] + foreign
    if wrong:
        raise DetectorWeightsError(
            f"{path}: does not fit this Faster R-CNN (check model.backbone): "
            f"{len(wrong)} tensor(s) missing or of another shape, first {wrong[0]!r}"
        )
    model.load_state_dict(taken, strict=False)
    return skipped


def _freeze_batch_norm(model: torch.nn.Module) -> None:
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.eval()
            for parameter in module.parameters():
                parameter.requires_grad_(False)


def _batch(samples, flips, device):
    images, targets = [], []
    for sample, flip in zip(samples, flips):
        image = torch.from_numpy(sample.image).permute(2, 0, 1).float().div_(255.0)
        boxes = torch.from_numpy(sample.boxes).reshape(-1, 4)
        if flip:
            width = image.shape[2]
            image = image.flip(2)
            boxes = torch.stack([width - boxes[:, 2], boxes[:, 1], width - boxes[:, 0], boxes[:, 3]], dim=1)
        images.append(image.to(device))
        targets.append({"boxes": boxes.to(device), "labels": torch.from_numpy(sample.labels).to(device)})
    return images, targets


def _prepare_out(out: Path, stamp: dict, force: bool) -> None:
    """A new folder gets the stamp; a folder of the same run is resumed; another run's folder needs --force."""
    blocking = blocking_file(out)
    if blocking is not None or (os.path.lexists(out) and not out.is_dir()):
        raise DetectorTrainError(f"--out {out}: {blocking or out} is a file, not a folder; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    path = out / RECIPE_FILE
    if path.is_file():
        if json.loads(path.read_text(encoding="utf-8")) == json.loads(json.dumps(stamp)):
            return
        if not force:
            raise DetectorTrainError(
                f"{path}: {out} holds a detector run of another recipe, root or start "
                "weights; choose another --out or pass --force to start over"
            )
    elif any(out.iterdir()) and not force:
        raise DetectorTrainError(f"{out}: not empty and not a detector run; choose another --out or pass --force")
    for name in (WEIGHTS_FILE, CLASSES_FILE, CHECKPOINT_FILE, LOG_FILE):
        (out / name).unlink(missing_ok=True)
    write_json_atomic(path, stamp)


def _loss_ends(out: Path) -> tuple[float, float]:
    """Mean logged loss of the first and of the last steps (10 each, or half the log when shorter)."""
    losses = [json.loads(line)["loss"] for line in _log_lines(out)]
    if not losses:
        return float("nan"), float("nan")
    n = max(1, min(10, len(losses) // 2))
    return sum(losses[:n]) / n, sum(losses[-n:]) / n


def _truncate_log(out: Path, step: int) -> None:
    """Keep the log lines of the steps the checkpoint holds (a crash may have logged a few more)."""
    if (out / LOG_FILE).is_file():
        lines = [line for line in _log_lines(out) if json.loads(line)["step"] <= step]
        write_text_atomic(out / LOG_FILE, "".join(line + "\n" for line in lines))


def _log_lines(out: Path) -> list[str]:
    """The log's whole lines: it is the one file appended to (a line per step), so a crash may leave a torn last
    line, which is dropped."""
    path = out / LOG_FILE
    text = path.read_text(encoding="utf-8") if path.is_file() else ""
    return [line for line in text.split("\n")[:-1] if line]
