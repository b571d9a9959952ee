"""The source manifest: what a reference ALFRED download holds, so a user can tell whether theirs reproduces it.

One JSON line per placement of a trajectory (alfred.pairs), or per trajectory without one: ``episode``,
``placement`` (null without one), ``alfred_split``, ``n_annotations``, ``status`` ('ok' = a usable placement, else the
reason code) and ``sha256`` of its traj_data.json. The shipped manifest ``manifests/alfred-json_2.1.0-placements.jsonl``
covers the train and valid trajectories of the six placement task types (6,286 files: 7,408 placements, 30 files
without one) of askforalfred/alfred ``data/json_2.1.0`` at commit f91f4c0c; it was made with
``alfredfc manifest --alfred-root ALFRED/json_2.1.0 --out manifests/alfred-json_2.1.0-placements.jsonl``. It holds
sha256s and counts only, no ALFRED content.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from alfredfc.alfred.types import TRAIN_VALID_SPLITS
from alfredfc.alfred.walk import EpisodeScan

MANIFEST_NAME = "alfred-json_2.1.0-placements.jsonl"


@dataclass(frozen=True)
class ManifestEntry:
    episode: str
    placement: int | None
    alfred_split: str
    n_annotations: int
    status: str
    sha256: str


@dataclass(frozen=True)
class ManifestComparison:
    """A scanned root against a manifest, over the task types and splits both cover."""

    manifest_path: Path
    matching: int
    missing: tuple[str, ...]  # in the manifest, absent from the root
    modified: tuple[str, ...]  # present, but traj_data.json's sha256 differs (or it could not be read)
    unlisted: tuple[str, ...]  # in the root, not in the manifest


def task_type_of(episode_id: str) -> str:
    """'train/pick_and_place_simple-Apple-None-Desk-3/trial_T...' -> 'pick_and_place_simple'."""
    return episode_id.split("/")[1].split("-")[0]


def manifest_entry(scan: EpisodeScan) -> ManifestEntry:
    return ManifestEntry(
        episode=scan.episode_id,
        placement=scan.placement,
        alfred_split=scan.alfred_split,
        n_annotations=len(scan.episode.annotations) if scan.episode is not None else 0,
        status=scan.status,
        sha256=scan.traj_sha256 or "",
    )


def manifest_lines(scans: Iterable[EpisodeScan]) -> list[str]:
    """The manifest's lines, one per train/valid scan (in walk order: per placement); ``alfredfc manifest`` writes
    them."""
    return [json.dumps(manifest_entry(s).__dict__) + "\n" for s in scans if s.alfred_split in TRAIN_VALID_SPLITS]


def read_manifest(path: Path) -> dict[tuple[str, int | None], ManifestEntry]:
    """(episode id, placement) -> entry; ValueError naming the file and line for a malformed line."""
    entries = {}
    for number, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), start=1):
        try:
            entry = ManifestEntry(**json.loads(line))
        except (ValueError, TypeError) as error:
            raise ValueError(f"{path}:{number}: not a manifest line ({error})") from None
        entries[entry.episode, entry.placement] = entry
    return entries


def compare_with_manifest(
    scans: Iterable[EpisodeScan],
    entries: dict[tuple[str, int | None], ManifestEntry],
    manifest_path: Path,
    splits: tuple[str, ...],
    task_types: tuple[str, ...],
) -> ManifestComparison:
    """Compare the trajectories (their sha256) over the scanned ``splits`` and ``task_types`` that the manifest also
    covers."""
    task_types = set(task_types) & {task_type_of(e.episode) for e in entries.values()}
    found = {
        s.episode_id: s.traj_sha256
        for s in scans
        if s.alfred_split in TRAIN_VALID_SPLITS
        and s.alfred_split in splits
        and task_type_of(s.episode_id) in task_types
    }
    expected = {
        e.episode: e.sha256
        for e in entries.values()
        if e.alfred_split in splits and task_type_of(e.episode) in task_types
    }
    return ManifestComparison(
        manifest_path=Path(manifest_path),
        matching=sum(1 for e, sha in expected.items() if found.get(e) == sha),
        missing=tuple(sorted(e for e in expected if e not in found)),
        modified=tuple(sorted(e for e, sha in expected.items() if e in found and found[e] != sha)),
        unlisted=tuple(sorted(e for e in found if e not in expected)),
    )
