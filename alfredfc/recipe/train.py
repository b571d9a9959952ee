"""The training recipe (recipes/shefu.toml) of ``alfredfc train``."""

from __future__ import annotations

from dataclasses import dataclass, field

from alfredfc.model.config import ModelConfig
from alfredfc.recipe import subsection

# [model]: the sizes and choices of ModelConfig a recipe sets (the kind comes from --model, the vocabulary size
# from the tokenizer); ModelConfig checks them once the kind is known
TrainModelConfig = subsection(ModelConfig, (
    "max_tokens", "hidden", "layers", "heads", "ffn_ratio", "dropout", "context_regions", "context", "pool_sequence",
    "pool_width", "keep_unpooled"), "TrainModelConfig", check=False)


@dataclass(frozen=True)
class OptimisationConfig:
    """``[train]``: Adam and the schedule of steps and evaluations."""

    steps: int = 20000
    eval_every: int = 2000  # validation accuracy every N steps; test at the best one
    batch_size: int = 8
    lr: float = 8e-5
    beta1: float = 0.9
    beta2: float = 0.999
    lambda_targ: float = 1.0
    lambda_dest: float = 1.0
    eval_batch_size: int = 64  # no effect on results


@dataclass(frozen=True)
class TokenizerConfig:
    """``[tokenizer]``: "bert-base-uncased" (the shipped vocabulary), "train-split" or a vocab.txt path."""

    vocab: str = "bert-base-uncased"
    vocab_size: int = 30522  # upper bound for a train-split vocabulary
    lowercase: bool = True


@dataclass(frozen=True)
class TrainRecipe:
    model: TrainModelConfig = field(default_factory=TrainModelConfig)
    train: OptimisationConfig = field(default_factory=OptimisationConfig)
    tokenizer: TokenizerConfig = field(default_factory=TokenizerConfig)
