"""Train SHeFU, its ablations or the extended-TDU baseline on a built ALFRED-fc dataset (five seeds by default)."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from alfredfc.train import add_arguments as add_train_arguments

    add_train_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from alfredfc.train import run as run_training

    return run_training(args)
