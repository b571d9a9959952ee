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

    steps: int = ranged(20000, 1)
    eval_every: int = ranged(2000, 1)  # validation accuracy every N steps; test at the best one
    batch_size: int = ranged(8, 1)
    lr: float = ranged(8e-5, above=0)
    beta1: float = ranged(0.9, 0, below=1)
    beta2: float = ranged(0.999, 0, below=1)
    lambda_targ: float = ranged(1.0, 0)
    lambda_dest: float = ranged(1.0, 0)
    eval_batch_size: int = ranged(64, 1)  # no effect on results


@dataclass(frozen=True)
class TokenizerConfig:
    """``[tokenizer]``: "bert-base-uncased" (the shipped vocabulary), "train-split" or a vocab.txt path."""

    vocab: str = "bert-base-uncased"
    vocab_size: int = ranged(30522, 1)  # upper bound for a train-split vocabulary
    lowercase: bool = True


@dataclass(frozen=True)
class TrainRecipe:
    model: TrainModelConfig = field(default_factory=TrainModelConfig)
    train: OptimisationConfig = field(default_factory=OptimisationConfig)
    tokenizer: TokenizerConfig = field(default_factory=TokenizerConfig)
