"""Checkpoints of both trainers (the model's, alfredfc.training, and the detector's, alfredfc.detector.train): the
atomic save, the resume and the state-dict reading, in one place.

Everything is a plain dict of tensors and numbers, so it loads with ``torch.load(weights_only=True)``; a save is
``dataset.io.write_bytes_atomic`` (temporary name, fsync, rename), so an interrupted save leaves the previous file
whole.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import torch

from alfredfc.dataset.io import write_bytes_atomic
from alfredfc.errors import AlfredfcError


def save_atomic(value, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save(value, buffer)
    write_bytes_atomic(path, buffer.getvalue())


def save_checkpoint(path: Path, model: torch.nn.Module, optimizer: torch.optim.Optimizer, step, **state) -> None:
    """What a resume needs: model, optimiser, step, and the trainer's own ``state`` (RNG states, history)."""
    save_atomic({"model": model.state_dict(), "optimizer": optimizer.state_dict(), "step": step, **state}, path)


def load_checkpoint(
    path: Path, model: torch.nn.Module, optimizer: torch.optim.Optimizer, error: type[AlfredfcError]
) -> dict | None:
    """Load a ``save_checkpoint`` file into ``model`` and ``optimizer`` and return it (None when there is none);
    a truncated or foreign file raises ``error`` naming it."""
    if not path.is_file():
        return None
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
        model.load_state_dict(checkpoint["model"])
        optimizer.load_state_dict(checkpoint["optimizer"])
    except Exception as failure:  # a truncated or foreign file: say which, do not guess
        raise error(f"{path}: cannot resume from this checkpoint ({failure}); delete it to start over") from None
    return checkpoint


def resume(
    path: Path,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    error: type[AlfredfcError],
    rng_key: str,
    generators: Mapping[str, torch.Generator] | None = None,
) -> dict | None:
    """A resume for either trainer: ``load_checkpoint``, then torch's global RNG state (saved under ``rng_key``) and
    each named generator's put back, so the resumed run draws what the uninterrupted one would; None: a fresh start."""
    checkpoint = load_checkpoint(path, model, optimizer, error)
    if checkpoint is not None:
        torch.set_rng_state(checkpoint[rng_key])
        for key, generator in (generators or {}).items():
            generator.set_state(checkpoint[key])
    return checkpoint


def read_state_dict(path: Path, error: type[AlfredfcError]) -> Mapping[str, torch.Tensor]:
    """A plain state dict (name -> tensor) from ``path``; anything else raises ``error`` naming the file."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as failure:  # torch raises several unrelated types for unreadable or unsafe files
        raise error(f"{path}: not a torch state dict loadable with weights_only=True ({failure})") from None
    if not isinstance(state, Mapping) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise error(
            f"{path}: expected a plain state dict (name -> tensor); for a training checkpoint save "
            "checkpoint['model'] on its own"
        )
    return state
