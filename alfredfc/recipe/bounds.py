"""The one table of bounds: what every numeric recipe key and numeric flag may be, and why.

A value that can exhaust memory or time (pixel sizes, region and token counts, widths, batch sizes, steps,
episodes, rows held at once) has an upper bound here, and its row says what grows with it; a value whose large
values are harmless (a stride, a limit, a checkpoint interval) has only its lower bound, and its row says why a
large one is harmless. A recipe key names its row with ``alfredfc.recipe.ranged(default, "row")``, a flag with
``alfredfc.recipe.flags.bounded("row")``; ``parse_section`` and the flags check them before a command does any
work, and a refusal names the key (or flag), the value, the range and the row's reason.

Plain data, no imports from the rest of alfredfc: the recipe tree and the commands read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ALFRED_FRAME_SIDE = 300  # ALFRED's frames are 300 x 300 (alfredfc.alfred.files reads them)
SEED_MAX = 2**32 - 1  # a seed every generator takes (numpy, torch, Python's random): 0..2**32 - 1
MAX_THREADS = 1024  # torch and OpenMP take more, but no machine alfredfc runs on has them


@dataclass(frozen=True)
class Range:
    """What a numeric value may be: ``low``..``high`` inclusive, ``below`` exclusive, ``above`` exclusive (None: no
    bound); a float must also be finite. ``why`` is the reason a refusal gives."""

    low: float | None = None
    high: float | None = None
    above: float | None = None
    below: float | None = None
    why: str = ""

    def problem(self, value) -> str:
        """'' when ``value`` is in range, else what it must be ("must be at least 1")."""
        if isinstance(value, float) and not math.isfinite(value):
            return "must be a finite number"
        low = (
            f"at least {self.low}" if self.low is not None else f"above {self.above}" if self.above is not None else ""
        )
        high = (
            f"at most {self.high}" if self.high is not None else f"below {self.below}" if self.below is not None else ""
        )
        inside = (
            (self.low is None or value >= self.low)
            and (self.high is None or value <= self.high)
            and (self.above is None or value > self.above)
            and (self.below is None or value < self.below)
        )
        return "" if inside else "must be " + " and ".join(bound for bound in (low, high) if bound)

    def reason(self) -> str:
        """`` (why)`` for a refusal's end, '' where the row gives none."""
        return f" ({self.why})" if self.why else ""


def _count(high: int | None, why: str, low: int = 1) -> Range:
    return Range(low, high, why=why)


HARMLESS = "a large value only does less, never more"

BOUNDS: dict[str, Range] = {
    # pixel sizes
    "detector_side": _count(
        2048,
        f"the detector resizes each {ALFRED_FRAME_SIDE} x {ALFRED_FRAME_SIDE} frame to this many pixels a side; its "
        "memory grows with the side squared, and 2048 is already 6.8 times ALFRED's side",
    ),
    "pixel_area": _count(None, f"a least area in pixels; {HARMLESS}", low=0),
    # region, proposal and frame counts
    "regions_per_frame": _count(
        1000, "regions kept per frame, each a 1024-float feature row written to the dataset and read by the model"
    ),
    "proposals": _count(None, f"the RPN never makes more than its pre-NMS count per feature level, so {HARMLESS}"),
    "context_regions": _count(
        1000,
        "K regions per frame in the model's sequence: no frame has more than detector.max_regions (at most 1000), "
        "and attention memory grows with the sequence length squared",
    ),
    "detector_batch": _count(
        256,
        "frames in one detector pass, held with their activations: memory grows with frames times side squared",
    ),
    "calibration_frames": _count(1024, "frames decoded and held in memory at once to set the int8 activation ranges"),
    "sampled_rois": _count(None, f"RoIs sampled per image are at most the proposals there are, so {HARMLESS}"),
    "positives_per_instruction": _count(
        None, f"an instruction has no more positive pairs than target x destination regions, so {HARMLESS}"
    ),
    "balance": Range(
        above=0,
        why="negatives per positive: the sampler keeps what it can balance, so a large one only keeps fewer positives",
    ),
    # the model's sizes
    "tokens": _count(
        512, "instruction tokens in the sequence: BERT's 512 positions; attention memory grows with their square", low=2
    ),
    "width": _count(4096, "parameters and activations grow with the width squared; 4096 is 4 times BERT-large's 1024"),
    "layers": _count(48, "parameters, activations and time grow with the layers; 48 is twice BERT-large's 24"),
    "heads": _count(128, "attention memory grows with the heads; 128 is 8 times BERT-large's 16"),
    "ffn_ratio": _count(16, "the feed-forward layers' width is this times the layer's width; BERT's is 4"),
    "vocabulary": _count(262144, "rows of the embedding table (vocabulary x width floats); 262,144 is above XLM-R's"),
    # steps, batches, seeds, episodes, rows, threads
    "train_batch": _count(4096, "samples per step held in memory with their activations"),
    "steps": _count(10**7, "steps run one after another: 500 times the paper's 20,000; a larger value is a typo"),
    "interval": _count(None, f"an interval in steps; {HARMLESS}"),
    "warmup": _count(None, f"steps of warm-up; {HARMLESS}", low=0),
    "stride": _count(None, f"a frame stride; {HARMLESS}"),
    "seed": Range(0, SEED_MAX, why="a seed every generator takes (numpy, torch, Python's random)"),
    "seeds": _count(1000, "each seed is a full training run, one after another"),
    "episodes": _count(100000, "episodes rendered and written one by one: 12 times ALFRED's 8,055 demonstrations"),
    "count": _count(None, "a limit or a number of shards: a large one never makes more work than there is"),
    "index": _count(None, "a position, checked against what it indexes", low=0),
    "threads": _count(MAX_THREADS, "torch and OpenMP take more, but no machine alfredfc runs on has them"),
    "row_group_rows": _count(
        4096, "rows held in memory at once, each with 2 x K x 1024 feature floats (0.5 GB at 4096 rows and K = 16)"
    ),
    "shard_rows": _count(None, f"rows per file are written a row group at a time, so {HARMLESS}"),
    "gallery": _count(100, "samples per kind and split, each with its images inlined in the one HTML page"),
    "grid": _count(1024, "tiles of the one contact-sheet PNG, all held in memory"),
    "drawn": _count(1024, "tiles of the one error-grid PNG, all held in memory", low=0),
    # rates and weights (not sizes: bounded by what they mean)
    "rate": Range(above=0, why="a learning rate"),
    "momentum": Range(0, below=1, why="an exponential-average factor"),
    "fraction": Range(0, 1, why="a fraction: a probability, an IoU or a threshold on one"),
    "iou_threshold": Range(above=0, high=1, why="an IoU threshold: 0 would count every box as a hit"),
    "frame_area": Range(
        0, ALFRED_FRAME_SIDE**2, why=f"an area within ALFRED's {ALFRED_FRAME_SIDE} x {ALFRED_FRAME_SIDE} frame"
    ),
    "weight": Range(0, why="a loss weight or decay"),
    "noise_scale": Range(0, why="a noise scale in units of what it perturbs: a large one only drowns the signal"),
}
