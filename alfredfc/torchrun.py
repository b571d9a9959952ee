"""Where this process stands in a torchrun job, read from the RANK / WORLD_SIZE / LOCAL_RANK that torchrun sets."""

from __future__ import annotations

import os
from dataclasses import dataclass


@dataclass(frozen=True)
class Ranks:
    """This process's place in a torchrun job; Ranks() is a plain one-process run."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0  # the GPU index on this node


def torchrun_ranks() -> Ranks | None:
    """The ranks torchrun gave this process, or None when it was not started by torchrun."""
    if "RANK" not in os.environ or "WORLD_SIZE" not in os.environ:
        return None
    return Ranks(int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"]), int(os.environ.get("LOCAL_RANK", 0)))
