"""The one way a command turns its flags into a recipe: ``--recipe FILE``, repeated ``--set section.key=value``, and
a table of named flags, each overriding one recipe key (a flag wins over ``--set``); and the one way a numeric flag
is range-checked: a recipe key's flag by its field's row of the table of bounds (``alfredfc.recipe.bounds``), any
other numeric flag by its ``type`` here (``bounded("row")`` for a row of that table, ``SEED``, ``THREADS``,
``COUNT``...). Either refusal is one line naming the flag, the value, the range and why, before the command does
any work."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from alfredfc.errors import RecipeError
from alfredfc.recipe import Range, apply_overrides, key_range, load_recipe, parse_set_options
from alfredfc.recipe.bounds import BOUNDS


@dataclass(frozen=True)
class RecipeFlag:
    """``flag`` (``--min-size``) overrides the recipe key ``key`` (``detector.min_size``); ``options`` are its
    ``argparse.add_argument`` keywords beyond the name (type, choices, help)."""

    flag: str
    key: str
    options: dict = field(default_factory=dict)

    @property
    def dest(self) -> str:
        return self.flag.removeprefix("--").replace("-", "_")


def add_recipe_arguments(parser: argparse.ArgumentParser, default_recipe: Path, flags: Sequence[RecipeFlag]) -> None:
    parser.add_argument("--recipe", type=Path, default=default_recipe, help="recipe TOML (default: %(default)s)")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override any recipe key (TOML value syntax); repeatable",
    )
    for flag in flags:
        parser.add_argument(flag.flag, dest=flag.dest, **{"help": f"overrides {flag.key}", **flag.options})


def recipe_from_args(args: argparse.Namespace, kind: type, flags: Sequence[RecipeFlag]):
    """The effective recipe: ``args.recipe`` of kind ``kind``, then ``args.set``, then the flags given (each checked
    against its key's Range first, so that the error names the flag)."""
    overrides = parse_set_options(args.set)
    for flag in flags:
        value = getattr(args, flag.dest, None)
        if value is not None:
            allowed = key_range(kind, flag.key)
            problem = (
                allowed.problem(value)
                if allowed and isinstance(value, (int, float)) and not isinstance(value, bool)
                else ""
            )
            if problem:
                raise RecipeError(f"{flag.flag} {value!r}: {problem} (recipe key {flag.key}){allowed.reason()}")
            overrides[flag.key] = value
    return apply_overrides(load_recipe(args.recipe, kind), overrides)


def bounded(row: str, convert: type = int):
    """An argparse ``type``: an integer (or ``convert``: float) in the range of the row ``row`` of ``BOUNDS``; anything
    else is argparse's one-line error naming the flag, the range and the row's reason ("argument --threads: must be
    at least 1 and at most 1024, got -1 (...)")."""
    return _typed(convert, "an integer" if convert is int else "a number", BOUNDS[row])


def _typed(convert, expected: str, allowed: Range):
    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {expected}") from None
        problem = allowed.problem(value)
        if problem:
            raise argparse.ArgumentTypeError(f"{problem}, got {text}{allowed.reason()}")
        return value

    parse.allowed = allowed  # what tests/recipe/test_bounds.py finds every numeric flag's range by
    return parse


SEED = bounded("seed")
THREADS = bounded("threads")
COUNT = bounded("count")  # how many of something where more is harmless (a limit, shards): at least one
INDEX = bounded("index")  # a position: 0 or more
