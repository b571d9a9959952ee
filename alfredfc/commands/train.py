"""Train SHeFU, its ablations or the extended-TDU baseline on a built ALFRED-fc dataset (five seeds by default).

Per seed, ``RUN/seed-<s>/`` holds the run's config, vocabulary, checkpoints, metrics and loss curve
(alfredfc.training.runs); ``RUN/summary.json`` has the test accuracy over seeds as mean +- std (sample std), as in
the paper's Table I. Under torchrun each process trains on its slice of every step's batch (DistributedDataParallel),
so the result is the one-process run's; only rank 0 writes files. Rerun the same command to resume.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from alfredfc.errors import RecipeError
from alfredfc.model.config import BLIND_INPUTS
from alfredfc.model.kinds import MODEL_KINDS
from alfredfc.paths import DEFAULT_TRAIN_RECIPE
from alfredfc.recipe import DEVICES, parse_value
from alfredfc.recipe.bounds import SEED_MAX
from alfredfc.recipe.flags import SEED, THREADS, RecipeFlag, add_recipe_arguments, bounded

PAPER_SEEDS = 5  # "the mean and standard deviation of the accuracy over five experimental runs"


# the flags that override one recipe key each; their values are TOML (--lr 1e-4), --vocab and --context strings
RECIPE_FLAGS = (
    *(
        RecipeFlag(flag, key, {"type": str if flag in ("--vocab", "--context") else parse_value})
        for flag, key in (
            ("--hidden", "model.hidden"),
            ("--layers", "model.layers"),
            ("--heads", "model.heads"),
            ("--dropout", "model.dropout"),
            ("--context-regions", "model.context_regions"),
            ("--max-tokens", "model.max_tokens"),
            ("--context", "model.context"),
            ("--steps", "train.steps"),
            ("--eval-every", "train.eval_every"),
            ("--batch-size", "train.batch_size"),
            ("--lr", "train.lr"),
            ("--vocab", "tokenizer.vocab"),
            ("--vocab-size", "tokenizer.vocab_size"),
        )
    ),
    RecipeFlag(
        "--blind",
        "model.blind",
        {
            "nargs": "?",
            "const": "features",
            "choices": BLIND_INPUTS[1:],
            "help": "the blind control: zero every region's feature (=geometry: its box geometry instead; "
            "=features+geometry: both)",
        },
    ),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "data", type=Path, help="a built ALFRED-fc dataset (OUT/) or an export of one (alfredfc export)"
    )
    parser.add_argument("--run-dir", type=Path, help="where checkpoints and metrics go (default: runs/<model>)")
    parser.add_argument("--model", choices=MODEL_KINDS, default="shefu")
    parser.add_argument("--seed", type=SEED, default=0, help="first seed")
    parser.add_argument(
        "--seeds",
        type=bounded("seeds"),
        default=PAPER_SEEDS,
        help=f"number of seeds (seed, seed+1, ...); default {PAPER_SEEDS}, the paper's five runs; "
        "--seeds 1 for a quick look",
    )
    add_recipe_arguments(parser, DEFAULT_TRAIN_RECIPE, RECIPE_FLAGS)
    parser.add_argument("--shuffle-labels", action="store_true", help="label-shuffled control run")
    parser.add_argument("--device", choices=DEVICES, default="cpu", help="AMP (bfloat16) on cuda")
    parser.add_argument("--threads", type=THREADS, default=None, help="torch CPU threads")


def run(args: argparse.Namespace) -> int:
    import torch

    from alfredfc.recipe.flags import recipe_from_args
    from alfredfc.training.recipe import TrainRecipe
    from alfredfc.training.results import format_summary
    from alfredfc.training.runs import TrainConfig
    from alfredfc.training.trainer import train_run

    if args.seed + args.seeds - 1 > SEED_MAX:
        raise RecipeError(f"--seed {args.seed} --seeds {args.seeds}: the last seed must be at most {SEED_MAX}")
    recipe = recipe_from_args(args, TrainRecipe, RECIPE_FLAGS)
    if args.threads:
        torch.set_num_threads(args.threads)
    configs = [
        TrainConfig(str(args.data), args.model, seed, args.shuffle_labels, recipe)
        for seed in range(args.seed, args.seed + args.seeds)
    ]
    summary = train_run(configs, args.run_dir or Path("runs") / args.model, args.device)
    if summary is not None:
        print(format_summary(summary))
    return 0
