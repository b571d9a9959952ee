"""Which pairs a detector's classes can serve, read before a frame is: a positive sample needs a region at IoU >= 0.7
with the target's box and one with the destination's, and a detector proposes the objects of the types it has a
class for (``alfredfc.recipe.published.named_types``). A pair whose target or destination type has no class gets a
positive only where a box of another class happens to fit that object, so the share of pairs with both types named
bounds, in kind, the pairs that give samples (``scan``, ``stats --alfred-root`` and ``report`` show it)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

from alfredfc.alfred.pairs import PLACEMENT_TASK_TYPES
from alfredfc.alfred.types import ALL_SPLITS
from alfredfc.recipe.published import named_types

PairTypes = tuple[str, str, str, str]  # (task type, ALFRED split, target type, destination type) of one pair


@dataclass(frozen=True)
class CoverageRow:
    """Pairs of one group, and how many of them have the target's, the destination's and both types named."""

    pairs: int
    target: int
    destination: int
    both: int


@dataclass(frozen=True)
class Coverage:
    classes: str  # what the class names are: "coco", a preset's name or a class-names file
    task_types: dict[str, CoverageRow]  # per task type, then "all"
    splits: dict[str, CoverageRow]  # per ALFRED split
    unnamed_targets: dict[str, int]  # target types without a class -> their pairs, most first
    unnamed_destinations: dict[str, int]


def _row(rows: list[tuple[bool, bool]]) -> CoverageRow:
    return CoverageRow(len(rows), sum(t for t, _ in rows), sum(d for _, d in rows), sum(t and d for t, d in rows))


def _most_first(counts: Counter) -> dict[str, int]:
    return dict(sorted(counts.items(), key=lambda item: (-item[1], item[0])))


def coverage(pairs: Iterable[PairTypes], class_names: tuple[str, ...], classes: str) -> Coverage:
    """The coverage of ``pairs`` by a detector with these class names (index 0 the background)."""
    named = named_types(class_names)
    by_type: dict[str, list[tuple[bool, bool]]] = {}
    by_split: dict[str, list[tuple[bool, bool]]] = {}
    unnamed_targets, unnamed_destinations = Counter(), Counter()
    for task_type, split, target, destination in pairs:
        flags = (target in named, destination in named)
        by_type.setdefault(task_type, []).append(flags)
        by_split.setdefault(split, []).append(flags)
        unnamed_targets.update([target] if not flags[0] else [])
        unnamed_destinations.update([destination] if not flags[1] else [])
    order = {task_type: k for k, task_type in enumerate(PLACEMENT_TASK_TYPES)}
    rows = {t: _row(by_type[t]) for t in sorted(by_type, key=lambda t: (order.get(t, len(order)), t))}
    rows["all"] = _row([f for flags in by_type.values() for f in flags])
    return Coverage(
        classes=classes,
        task_types=rows,
        splits={split: _row(by_split[split]) for split in ALL_SPLITS if split in by_split},
        unnamed_targets=_most_first(unnamed_targets),
        unnamed_destinations=_most_first(unnamed_destinations),
    )


def share(part: int, whole: int) -> str:
    return f"{100 * part / whole:.1f}%" if whole else "-"


def format_coverage(found: Coverage) -> str:
    """The coverage as text: one line per task type and per split, then the types without a class."""
    lines = [
        f"detector classes {found.classes}: pairs whose types it can name",
        f"{'pairs of':<36}{'pairs':>7}{'target':>9}{'destination':>13}{'both':>9}",
    ]
    for name, row in [*found.task_types.items(), *found.splits.items()]:
        lines.append(
            f"{name:<36}{row.pairs:>7}{share(row.target, row.pairs):>9}"
            f"{share(row.destination, row.pairs):>13}{share(row.both, row.pairs):>9}"
        )
    for side, unnamed in (("target", found.unnamed_targets), ("destination", found.unnamed_destinations)):
        listed = ", ".join(f"{name} {count}" for name, count in unnamed.items())
        lines.append(f"{side} types it cannot name (pairs): {listed or 'none'}")
    return "\n".join(lines)


def scan_pair_types(scans) -> list[PairTypes]:
    """The ``PairTypes`` of every placement of ``alfredfc.alfred.walk`` scans (those with a pair)."""
    return [
        (scan.episode.task_type, scan.alfred_split, scan.pair.object_type, scan.pair.receptacle_type)
        for scan in scans
        if scan.pair is not None
    ]
