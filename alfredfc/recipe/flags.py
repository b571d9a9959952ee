"""The one way a command turns its flags into a recipe: ``--recipe FILE``, repeated ``--set section.key=value``, and
a table of named flags, each overriding one recipe key (a flag wins over ``--set``)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from alfredfc.recipe import apply_overrides, load_recipe, parse_set_options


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
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override any recipe key (TOML value syntax); repeatable")
    for flag in flags:
        parser.add_argument(flag.flag, dest=flag.dest, **{"help": f"overrides {flag.key}", **flag.options})


def recipe_from_args(args: argparse.Namespace, kind: type, flags: Sequence[RecipeFlag]):
    """The effective recipe: ``args.recipe`` of kind ``kind``, then ``args.set``, then the flags given."""
    overrides = parse_set_options(args.set)
    for flag in flags:
        value = getattr(args, flag.dest, None)
        if value is not None:
            overrides[flag.key] = value
    return apply_overrides(load_recipe(args.recipe, kind), overrides)
