"""What the runtime backends of the detector share: the part of the detector they run (``DetectorTrunk``), int8
calibration frames from the root being built, the hash a quantised model is cached under, and writing a cached
model whole or not at all."""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import torch

from alfredfc.alfred.frames import frame_path, load_frame
from alfredfc.alfred.walk import EpisodeScan
from alfredfc.errors import BuildError, EpisodeError, RecipeError


class DetectorTrunk(torch.nn.Module):
    """What a runtime backend runs: the folded backbone + FPN and the RPN head's convolutions, a float32 NCHW batch
    in, one flat tuple out: the FPN maps, then each level's objectness, then each level's box deltas.

    These convolutions hold nearly all of the arithmetic (at 800x800 the RPN head's 3x3 convolution alone is 31
    GMAC, by count, beside the ResNet-50 backbone + FPN's 88); what stays torch's (anchors, proposal top-n and NMS,
    RoI pooling, the detections' NMS) is cheap, data-dependent and exact in float32.
    """

    def __init__(self, backbone: torch.nn.Module, rpn_head: torch.nn.Module):
        super().__init__()
        self.backbone = backbone
        self.rpn_head = rpn_head

    def forward(self, batch: torch.Tensor) -> tuple[torch.Tensor, ...]:
        maps = list(self.backbone(batch).values())
        objectness, deltas = self.rpn_head(maps)
        return (*maps, *objectness, *deltas)


class RuntimeTrunk:
    """A ``DetectorTrunk`` made over for a runtime: called like it (a float32 NCHW batch -> its flat tuple, as
    float32 torch tensors). A runtime module subclasses it: ``PACKAGES`` (whose versions decide the outputs),
    ``_prepare`` (convert, quantise with ``calibration()``'s transformed frames for int8, cache in ``cache``),
    ``__call__`` and ``float_precision`` (what its float layers run in on this CPU)."""

    PACKAGES: tuple[str, ...] = ()

    def __init__(
        self,
        trunk: DetectorTrunk,
        backend: str,
        sample: torch.Tensor,
        calibration: Callable[[], list[torch.Tensor]] | None,
        cache: Path | None,
        threads: int,
    ):
        self.backend = backend
        self.threads = threads
        if backend.endswith("int8") and calibration is None:
            raise RecipeError(
                f"detector backend {backend!r} needs calibration frames (a build gives them from its root)"
            )
        self._prepare(trunk, sample, calibration, cache)

    def __call__(self, batch: torch.Tensor) -> list[torch.Tensor]:
        raise NotImplementedError

    def float_precision(self) -> str:
        raise NotImplementedError

    def _prepare(self, trunk: DetectorTrunk, sample: torch.Tensor, calibration, cache: Path | None) -> None:
        raise NotImplementedError


def require(package: str, backend: str):
    """The runtime's module, or a RecipeError saying what to install."""
    try:
        return importlib.import_module(package)
    except ImportError as error:
        raise RecipeError(
            f"detector backend {backend!r} needs {package}: pip install 'alfredfc[cpu-fast]' -c constraints.txt "
            f"({error})"
        ) from error


def as_tensors(outputs) -> list[torch.Tensor]:
    """A runtime's outputs as float32 torch tensors (no copy where they already are float32)."""
    return [torch.from_numpy(np.asarray(output, dtype=np.float32)) for output in outputs]


@dataclass(frozen=True, eq=False)
class CalibrationFrames:
    """The int8 calibration frames of a build: RGB uint8 frames from its own root, and a digest of their pixels."""

    frames: tuple[np.ndarray, ...]
    digest: str  # sha256 over the frames' pixels, in order
    description: str  # how many and chosen how, for the manifest


def calibration_frames(scans: Sequence[EpisodeScan], count: int) -> CalibrationFrames:
    """Up to ``count`` frames of the usable episodes: both frames of each pair (before the grasp, after the place),
    from ``count / 2`` pairs spread evenly over the episodes in walk order (all of them when fewer); a frame that
    cannot be read is left out (its episode is rejected by the extract stage)."""
    pairs = max(1, (count + 1) // 2)
    picked = [scans[int(i)] for i in np.unique(np.linspace(0, len(scans) - 1, min(pairs, len(scans))).round())]
    frames, digest = [], hashlib.sha256()
    for scan in picked:
        for index in (scan.pair.target_image_index, scan.pair.destination_image_index):
            if len(frames) == count:
                break
            try:
                frame = load_frame(frame_path(scan.episode, index))
            except EpisodeError:
                continue
            frames.append(frame)
            digest.update(frame.tobytes())
    if not frames:
        raise BuildError(f"no readable calibration frame among the {len(picked)} episodes picked for int8")
    description = (
        f"{len(frames)} frames: before-grasp and after-place frames of {len(picked)} of the "
        f"{len(scans)} usable episodes, evenly spaced in walk order"
    )
    return CalibrationFrames(tuple(frames), digest.hexdigest(), description)


def cache_key(
    trunk: torch.nn.Module,
    backend: str,
    calibration: CalibrationFrames | None,
    input_size: Sequence[int],
    packages: Sequence[str],
) -> str:
    """The hash a quantised model is cached under: the trunk's weights, the calibration frames, the versions."""
    digest = hashlib.sha256()
    for name, tensor in trunk.state_dict().items():
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    digest.update(
        json.dumps(
            {
                "backend": backend,
                "input_size": list(input_size),
                "calibration": calibration.digest if calibration is not None else None,
                "versions": package_versions(packages),
            },
            sort_keys=True,
        ).encode()
    )
    return digest.hexdigest()


def package_versions(packages: Sequence[str]) -> dict[str, str | None]:
    """Installed version of each package (None where absent)."""
    versions = {}
    for name in packages:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def save_whole(folder: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` into a temporary sibling of ``folder``, then renamed to it: a killed build leaves no half
    model."""
    partial = folder.with_name(folder.name + f".part-{os.getpid()}")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    write(partial)
    shutil.rmtree(folder, ignore_errors=True)
    partial.rename(folder)
