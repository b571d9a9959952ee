"""Recipes: TOML files of named parameters, read into a tree of frozen dataclasses that CLI flags override.

Each recipe kind is a dataclass whose fields are its top-level keys and sections (``alfredfc.recipe.build``,
``.detector``, ``.train``); a section is the frozen config of the stage that owns it (``[detector]`` is
``DetectorConfig``, ``[samples]`` is ``SampleConfig``...). Every table of every kind is read by one rule,
``parse_section``: a missing key takes the field's default (the value of the shipped recipe, whose comment says
where it comes from), an unknown key is an error naming the file and the known keys, a value of the wrong type is
an error, a number outside its field's ``Range`` (declared with ``ranged``) is an error naming the key, and the
section's own checks (its ``__post_init__``) run on it. ``recipe_dict`` is the inverse: the tree
as TOML/JSON values, which is what manifests and run folders record.

A recipe may start from another: ``base = "alfred-fc.toml"`` (relative to the file) takes that recipe and replaces
the keys this file names. Overrides are ``section.key=value`` strings whose value is TOML
(``detector.device="cuda"``, ``split.sizes.val=100``; a bare word is taken as a string); only keys of the recipe
can be overridden, so a typo is an error, not a silent no-op.
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from alfredfc.errors import RecipeError
from alfredfc.recipe.bounds import BOUNDS, Range

DEVICES = ("cpu", "cuda")  # the device types a command's --device and a recipe's device keys name
_RANGE = "alfredfc.range"  # the dataclass field metadata key of a numeric range


def ranged(default, bound: str, **metadata):
    """A numeric dataclass field that must lie in the range of the row ``bound`` of ``BOUNDS``: ``parse_section``
    checks it, so a recipe file, a ``--set`` and a command's flag are refused alike, with one line naming the key
    (or the flag), the value, the range and the row's reason."""
    return dataclasses.field(default=default, metadata={_RANGE: BOUNDS[bound], **metadata})


def seed_field(default: int = 0):
    """A seed: ``ranged`` 0..SEED_MAX."""
    return ranged(default, "seed")


def key_range(kind: type, dotted: str) -> Range | None:
    """The Range of the dotted recipe key ``dotted`` of the dataclass ``kind``, None when it has none."""
    *sections, key = dotted.split(".")
    for section in sections:
        kind = typing.get_type_hints(kind).get(section)
        if not dataclasses.is_dataclass(kind):
            return None
    field = {field.name: field for field in dataclasses.fields(kind)}.get(key)
    return field.metadata.get(_RANGE) if field is not None else None


def parse_section(section_class: type, table: object, where: str):
    """``table`` (a TOML table) as an instance of the dataclass ``section_class``, by the one rule of the module
    docstring; ``where`` names the file and table in errors ("recipes/demo.toml [detector]")."""
    check_keys(section_class, table, where)
    hints = typing.get_type_hints(section_class)
    values = {key: _value(hints[key], value, where, key) for key, value in table.items()}
    for field in dataclasses.fields(section_class):
        problem = (
            field.metadata[_RANGE].problem(values[field.name])
            if _RANGE in field.metadata and field.name in values
            else ""
        )
        if problem:
            allowed = field.metadata[_RANGE]
            raise RecipeError(f"{where}: {field.name} {problem}, got {values[field.name]!r}{allowed.reason()}")
    try:
        return section_class(**values)
    except (TypeError, ValueError) as error:
        raise RecipeError(f"{where}: {error}") from None


def check_keys(section_class: type, table: object, where: str) -> None:
    """RecipeError unless ``table`` and its sub-tables are tables holding only keys of ``section_class``."""
    if not isinstance(table, Mapping):
        raise RecipeError(f"{where}: expected a table, got {table!r}")
    known = [field.name for field in dataclasses.fields(section_class)]
    unknown = [key for key in table if key not in known]
    if unknown:
        raise RecipeError(f"{where}: unknown key(s) {unknown}; known: {known}")
    hints = typing.get_type_hints(section_class)
    for key, value in table.items():
        if dataclasses.is_dataclass(hints[key]):
            check_keys(hints[key], value, f"{where} [{key}]")


def _value(kind, value, where: str, key: str):
    """``value`` checked against the field type ``kind``; kept as given (an int stays an int in a float field, so
    what a recipe says is what its manifest records)."""
    if dataclasses.is_dataclass(kind):
        return parse_section(kind, value, f"{where} [{key}]")
    origin, arguments = typing.get_origin(kind), typing.get_args(kind)
    if kind is Path or set(arguments) == {Path, type(None)}:  # a path; "" in TOML is none
        _check(isinstance(value, str), value, "a path string", where, key)
        return Path(value) if value else None
    if origin is tuple:
        _check(isinstance(value, (list, tuple)), value, "a list", where, key)
        return tuple(_value(arguments[0], item, where, key) for item in value)
    if origin is Mapping:
        _check(isinstance(value, Mapping), value, "a table", where, key)
        return {str(name): _value(arguments[1], item, where, f"{key}.{name}") for name, item in value.items()}
    expected = {bool: (bool,), int: (int,), float: (int, float), str: (str,)}[kind]
    _check(
        isinstance(value, expected) and (kind is bool or not isinstance(value, bool)),
        value,
        {bool: "true or false", int: "an integer", float: "a number", str: "a string"}[kind],
        where,
        key,
    )
    return value


def check_choice(key: str, value, choices: Sequence) -> None:
    """A section's check that ``value`` of the dotted ``key`` is one of ``choices`` (ValueError naming them)."""
    if value not in choices:
        raise ValueError(f"{key} must be one of {tuple(choices)}, got {value!r}")


def _check(ok: bool, value, expected: str, where: str, key: str) -> None:
    if not ok:
        raise RecipeError(f"{where}: {key} must be {expected}, got {value!r}")


def recipe_dict(section) -> dict:
    """The inverse of ``parse_section``: a section (or a whole recipe) as TOML values, fields in their order."""
    return {field.name: _plain(getattr(section, field.name)) for field in dataclasses.fields(section)}


def _plain(value):
    if dataclasses.is_dataclass(value):
        return recipe_dict(value)
    if isinstance(value, tuple):
        return [_plain(item) for item in value]
    if isinstance(value, Mapping):
        return {name: _plain(item) for name, item in value.items()}
    if isinstance(value, Path):
        return str(value)
    return "" if value is None else value


def subsection(owner: type, keys: Sequence[str], name: str, check: bool = True) -> type:
    """A section holding ``keys`` of the dataclass ``owner`` (the detector trainer's ``[model]`` is part of a
    ``DetectorConfig``): the owner's types and defaults, one place for both. With ``check`` the owner's checks run
    on its values (without, where they depend on more than the section: the model kind of ``alfredfc train``)."""
    owner_fields, hints = {field.name: field for field in dataclasses.fields(owner)}, typing.get_type_hints(owner)

    def check_values(self) -> None:
        owner(**{key: getattr(self, key) for key in keys})

    return dataclasses.make_dataclass(
        name,
        [
            (key, hints[key], dataclasses.field(default=owner_fields[key].default, metadata=owner_fields[key].metadata))
            for key in keys
        ],
        frozen=True,
        namespace={"__post_init__": check_values} if check else {},
    )


def load_recipe(path: Path, kind: type):
    """The recipe of kind ``kind`` (a dataclass) in the TOML file ``path``, its ``base`` chain resolved."""
    return parse_section(kind, _table(Path(path), kind), str(path))


def _table(path: Path, kind: type) -> dict:
    """The file's table merged over its base's; each file's keys are checked against ``kind`` (an unknown key is
    reported in the file that says it), the values once merged."""
    try:
        with open(path, "rb") as f:
            table = tomllib.load(f)
    except FileNotFoundError:
        raise RecipeError(f"{path}: recipe file not found") from None
    except tomllib.TOMLDecodeError as error:
        raise RecipeError(f"{path}: not valid TOML ({error})") from None
    base = table.pop("base", None)
    check_keys(kind, table, str(path))
    if base is None:
        return table
    if not isinstance(base, str):
        raise RecipeError(f"{path}: base must be a recipe file name, got {base!r}")
    return _merged(_table(path.parent / base, kind), table)


def _merged(base: dict, table: Mapping) -> dict:
    """``base`` with the leaves of ``table`` replaced (tables merge key by key; the base's key order stays)."""
    merged = dict(base)
    for key, value in table.items():
        merged[key] = _merged(merged.get(key, {}), value) if isinstance(value, Mapping) else value
    return merged


def parse_value(text: str):
    """TOML value syntax; anything that is not a TOML value is the string itself."""
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(recipe, overrides: Mapping[str, object]):
    """``recipe`` with dotted keys replaced (``{"detector.min_size": 300}``), checked by the same rule."""
    table = recipe_dict(recipe)
    for dotted, value in overrides.items():
        *sections, key = dotted.split(".")
        leaf = table
        for section in sections:
            if not isinstance(leaf.get(section), dict):
                raise RecipeError(f"unknown recipe section {'.'.join(sections)!r} in override {dotted!r}")
            leaf = leaf[section]
        if key not in leaf:
            raise RecipeError(f"unknown recipe key {dotted!r} (known here: {', '.join(sorted(leaf))})")
        if isinstance(leaf[key], dict):
            raise RecipeError(f"{dotted!r} is a section; override one of its keys")
        leaf[key] = value
    return parse_section(type(recipe), table, "overridden recipe")


def parse_set_options(options: Sequence[str]) -> dict[str, object]:
    """``["a.b=1", ...]`` from repeated ``--set`` flags into ``{"a.b": 1}``."""
    overrides = {}
    for option in options:
        if "=" not in option:
            raise RecipeError(f"--set {option!r}: expected section.key=value")
        key, text = option.split("=", 1)
        overrides[key.strip()] = parse_value(text.strip())
    return overrides
