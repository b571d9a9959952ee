"""Recipes: TOML files of named parameters that CLI flags override.

A recipe is read with ``tomllib`` into plain nested dicts (tables = sections). Overrides are ``section.key=value``
strings whose value is TOML (``detector.device="cuda"``, ``split.sizes.val=100``; a bare word is taken as a string).
Only keys the recipe already has can be overridden, so a typo is an error, not a silent no-op.
A recipe may start from another: ``base = "alfred-fc.toml"`` (relative to the file) takes that recipe and overrides
the keys this file names, under the same rule.
"""

from __future__ import annotations

import copy
import dataclasses
import sys
from collections.abc import Mapping
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


class RecipeError(ValueError):
    pass


def load_recipe(path: Path) -> dict:
    path = Path(path)
    try:
        with open(path, "rb") as f:
            recipe = tomllib.load(f)
    except FileNotFoundError:
        raise RecipeError(f"{path}: recipe file not found") from None
    except tomllib.TOMLDecodeError as error:
        raise RecipeError(f"{path}: not valid TOML ({error})") from None
    base = recipe.pop("base", None)
    if base is None:
        return recipe
    try:
        return apply_overrides(load_recipe(path.parent / base), _dotted(recipe))
    except RecipeError as error:
        raise RecipeError(f"{path}: {error}") from None


def _dotted(table: dict, prefix: str = "") -> dict[str, object]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``: the leaves of a nested table."""
    leaves = {}
    for key, value in table.items():
        if isinstance(value, dict):
            leaves.update(_dotted(value, f"{prefix}{key}."))
        else:
            leaves[f"{prefix}{key}"] = value
    return leaves


def parse_value(text: str):
    """TOML value syntax; anything that is not a TOML value is the string itself."""
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(recipe: dict, overrides: dict[str, object]) -> dict:
    """A copy of ``recipe`` with dotted keys replaced; unknown keys raise RecipeError."""
    result = copy.deepcopy(recipe)
    for dotted, value in overrides.items():
        *sections, key = dotted.split(".")
        table = result
        for section in sections:
            if not isinstance(table.get(section), dict):
                raise RecipeError(f"unknown recipe section {'.'.join(sections)!r} in override {dotted!r}")
            table = table[section]
        if key not in table:
            known = ", ".join(sorted(table))
            raise RecipeError(f"unknown recipe key {dotted!r} (known here: {known})")
        if isinstance(table[key], dict):
            raise RecipeError(f"{dotted!r} is a section; override one of its keys")
        table[key] = value
    return result


def parse_set_options(options: list[str]) -> dict[str, object]:
    """``["a.b=1", ...]`` from repeated ``--set`` flags into ``{"a.b": 1}``."""
    overrides = {}
    for option in options:
        if "=" not in option:
            raise RecipeError(f"--set {option!r}: expected section.key=value")
        key, text = option.split("=", 1)
        overrides[key.strip()] = parse_value(text.strip())
    return overrides


def section_values(section: Mapping, config_class, name: str) -> dict:
    """A recipe table as keyword arguments of the dataclass ``config_class``; a key it has no field for is an error."""
    known = {field.name for field in dataclasses.fields(config_class)}
    unknown = sorted(set(section) - known)
    if unknown:
        raise RecipeError(f"[{name}]: unknown key(s) {unknown}; known: {sorted(known)}")
    return dict(section)
