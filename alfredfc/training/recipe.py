"""The training recipe (recipes/shefu.toml) of ``alfredfc train``."""

from __future__ import annotations

from dataclasses import dataclass, field

from alfredfc.model.config import ModelConfig
from alfredfc.recipe import ranged, subsection

# [model]: the sizes and choices of ModelConfig a recipe sets (the kind comes from --model, the vocabulary size
# from the tokenizer); ModelConfig checks them once the kind is known
TrainModelConfig = subsection(
    ModelConfig,
    (
        "max_tokens",
        "hidden",
        "layers",
        "heads",
        "ffn_ratio",
        "dropout",
        "context_regions",
        "context",
        "pool_sequence",
        "pool_width",
        "keep_unpooled",
        "blind",
    ),
    "TrainModelConfig",
    check=False,
)


@dataclass(frozen=True)
class OptimisationConfig:
    """``[train]``: Adam and the schedule of steps and evaluations."""

    steps: int = ranged(20000, "steps")
    eval_every: int = ranged(2000, "interval")  # validation accuracy every N steps; test at the best one
    batch_size: int = ranged(8, "train_batch")
    lr: float = ranged(8e-5, "rate")
    beta1: float = ranged(0.9, "momentum")
    beta2: float = ranged(0.999, "momentum")
    lambda_targ: float = ranged(1.0, "weight")
    lambda_dest: float = ranged(1.0, "weight")
    eval_batch_size: int = ranged(64, "train_batch")  # no effect on results


@dataclass(frozen=True)
class TokenizerConfig:
    """``[tokenizer]``: "bert-base-uncased" (the shipped vocabulary), "train-split" or a vocab.txt path."""

    vocab: str = "bert-base-uncased"
    vocab_size: int = ranged(30522, "vocabulary")  # upper bound for a train-split vocabulary
    lowercase: bool = True


@dataclass(frozen=True)
class TrainRecipe:
    model: TrainModelConfig = field(default_factory=TrainModelConfig)
    train: OptimisationConfig = field(default_factory=OptimisationConfig)
    tokenizer: TokenizerConfig = field(default_factory=TokenizerConfig)
