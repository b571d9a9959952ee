"""The chunk store: the build's resumable units of work under ``OUT/.work``, and the one place that names, writes,
reads, lists and checks their files (for the one-process build, a shard and a merge alike).

A chunk is ``CHUNK_PAIRS`` consecutive usable episodes of the sorted scan; chunk boundaries are global, so a shard's
chunk files are the one-process build's. Chunk ``i`` is ``chunks/{i:06d}.npz`` (the region rows of its pairs, each
tagged with its pair's ``slot``), ``images/{i:06d}-{slot:02d}-destination.png`` (each pair's masked destination
frame) and ``chunks/{i:06d}.json`` (one entry per episode: the pair's fields, or ``{"reject": line}``), written
last, so that its presence marks the chunk done. ``detector.json`` describes the detector that made the regions;
``shard.json`` marks a finished shard and signs its chunk files.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from alfredfc.alfred.records import FRAME_SIZE
from alfredfc.dataset.format import FRAMES, REGIONS, WORK
from alfredfc.dataset.io import file_checksums, link_atomic, sha256_file, to_json, write_bytes_atomic, write_json_atomic
from alfredfc.errors import BuildError

CHUNK_PAIRS = 16  # pairs per resumable unit of work
DETECTOR = "detector.json"
SHARD_MARKER = "shard.json"  # written when all of a shard's chunks are done
MARKER_KEYS = ("build_key", "shard", "chunks", "source", "scan_rejects", "files")


def partition(items: Sequence) -> list[Sequence]:
    """``items`` cut into the build's chunks."""
    return [items[i : i + CHUNK_PAIRS] for i in range(0, len(items), CHUNK_PAIRS)]


@dataclass(frozen=True)
class ChunkStore:
    """The chunks under ``work`` (``OUT/.work``)."""

    work: Path

    @classmethod
    def of(cls, out: Path) -> ChunkStore:
        return cls(Path(out) / WORK)

    def _arrays_path(self, index: int) -> Path:
        return self.work / "chunks" / f"{index:06d}.npz"

    def _entries_path(self, index: int) -> Path:
        return self.work / "chunks" / f"{index:06d}.json"

    def _destination_path(self, index: int, slot: int) -> Path:
        return self.work / "images" / f"{index:06d}-{slot:02d}-destination.png"

    def entries_file(self, index: int) -> Path:
        """The file of chunk ``index``'s entries (what a message about one of its pairs names)."""
        return self._entries_path(index)

    def done(self, index: int) -> bool:
        return self._entries_path(index).is_file()

    def write_destination(self, index: int, slot: int, png: bytes) -> None:
        write_bytes_atomic(self._destination_path(index, slot), png)

    def write(self, index: int, arrays: dict[str, list[np.ndarray]], entries: list[dict]) -> None:
        """The chunk's region rows (per array, the parts to concatenate) and entries; the entries last."""
        stacked = {name: np.concatenate(parts) if parts else _empty(name) for name, parts in arrays.items()}
        buffer = io.BytesIO()
        np.savez(buffer, **stacked)
        write_bytes_atomic(self._arrays_path(index), buffer.getvalue())
        write_bytes_atomic(self._entries_path(index), (to_json(entries) + "\n").encode("utf-8"))

    def entries(self, chunks: Iterable[int]) -> Iterator[tuple[int, list[dict]]]:
        """(index, entries) of the chunks ``chunks``, in their order."""
        for index in chunks:
            path = self._entries_path(index)
            try:
                yield index, json.loads(path.read_text(encoding="utf-8"))
            except ValueError as error:  # JSON or UTF-8
                raise self._corrupt(path, error) from None

    def arrays(self, index: int) -> dict[str, np.ndarray]:
        path = self._arrays_path(index)
        try:
            with np.load(path, allow_pickle=False) as chunk:
                return {name: chunk[name] for name in chunk.files}
        except (ValueError, EOFError, KeyError, zipfile.BadZipFile) as error:
            raise self._corrupt(path, error) from None

    def _corrupt(self, path: Path, error: Exception) -> BuildError:
        return BuildError(
            f"{path}: corrupt chunk ({type(error).__name__}: {error}); delete "
            f"{path.with_suffix('.json')} and rerun to rebuild it"
        )

    def destination(self, index: int, slot: int) -> bytes:
        return self._destination_path(index, slot).read_bytes()

    def files(self, chunks: Iterable[int]) -> list[str]:
        """The files (relative to ``work``) of the finished ``chunks``: arrays, entries and destination images."""
        names = []
        for chunk in chunks:
            names += [self._relative(self._arrays_path(chunk)), self._relative(self._entries_path(chunk))]
            names += sorted(
                self._relative(p) for p in (self.work / "images").glob(f"{chunk:06d}-*") if ".tmp-" not in p.name
            )
        return names

    def _relative(self, path: Path) -> str:
        return path.relative_to(self.work).as_posix()

    def missing(self, chunks: Iterable[int]) -> list[str]:
        """The entries and arrays files (by name) that ``chunks`` lack."""
        return [
            path.name
            for chunk in chunks
            for path in (self._entries_path(chunk), self._arrays_path(chunk))
            if not path.is_file()
        ]

    def signatures(self, chunks: Iterable[int]) -> dict[str, str]:
        """sha256 of the files of ``chunks``, for a shard marker."""
        return file_checksums(self.work, self.files(chunks))

    def check_signatures(self, signed: dict[str, str], chunks: Iterable[int]) -> None:
        """The files of ``chunks`` are those ``signed`` lists, byte for byte: nothing is merged from a changed or
        truncated chunk."""
        for name in sorted(set(self.files(chunks)) | set(signed)):
            redo = f"delete {self.work / 'chunks' / Path(name).name[:6]}.json and rerun that shard's build command"
            if name not in signed or not (self.work / name).is_file():
                where = "not listed in" if name not in signed else "missing, but listed in"
                raise BuildError(f"{self.work / name}: {where} {SHARD_MARKER}; {redo}")
            if sha256_file(self.work / name) != signed[name]:
                raise BuildError(
                    f"{self.work / name}: sha256 differs from {SHARD_MARKER} (changed or truncated); {redo}"
                )

    def gather(self, source: ChunkStore, chunks: Iterable[int]) -> None:
        """Hard links (copies across filesystems) of the files of ``source``'s ``chunks``."""
        for name in source.files(chunks):
            link_atomic(source.work / name, self.work / name)

    def space_needed(self, episodes: dict[int, int], regions_per_frame: int, final: bool = True) -> tuple[int, str]:
        """(bytes, how they were found): about what the rest of a build of the chunks ``episodes`` (index -> its
        episodes) takes under OUT: the chunks not done and, with ``final``, the finished dataset (the chunks' rows
        and destination images again, plus the target frames copied from the root), .work staying until the end.
        Measured per episode on the finished chunks; with none, bounded by ``regions_per_frame`` rows and a raw
        300x300 RGB image per frame."""
        done = [index for index in episodes if self.done(index)]
        total, done_episodes = sum(episodes.values()), sum(episodes[index] for index in done)
        if done_episodes:
            work = sum((self.work / name).stat().st_size for name in self.files(done)) / done_episodes
            targets = sum(
                os.path.getsize(entry["target_source"])
                for _, entries in self.entries(done)
                for entry in entries
                if os.path.isfile(entry.get("target_source", ""))
            )
            dataset, how = work + targets / done_episodes, f"about, as measured on {len(done)} finished chunk(s)"
        else:
            row = sum(np.dtype(a.dtype or "float32").itemsize * int(np.prod(a.shape)) for a in REGIONS.values())
            work = dataset = len(FRAMES) * (regions_per_frame * row + FRAME_SIZE * FRAME_SIZE * 3)
            how = f"at most, no chunk being finished: {regions_per_frame} regions and a raw image per frame"
        return int((total - done_episodes) * work + (total * dataset if final else 0)), how

    def has_detector(self) -> bool:
        return (self.work / DETECTOR).is_file()

    def write_detector(self, description: dict) -> None:
        write_json_atomic(self.work / DETECTOR, description)

    def detector(self) -> dict:
        return json.loads((self.work / DETECTOR).read_text(encoding="utf-8"))

    def write_marker(self, marker: dict) -> None:
        """The shard marker: ``MARKER_KEYS``, ``files`` being the ``signatures`` of the shard's chunks."""
        write_json_atomic(self.work / SHARD_MARKER, marker)

    def read_marker(self) -> dict:
        path = self.work / SHARD_MARKER
        if not path.is_file():
            raise BuildError(
                f"{self.work.parent}: not a finished shard build (no {WORK}/{SHARD_MARKER}); rerun its "
                "`alfredfc build --num-shards N --shard-index I` command to finish it"
            )
        try:
            marker = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise BuildError(f"{path}: not a shard marker ({error})") from error
        missing = [k for k in MARKER_KEYS if not isinstance(marker, dict) or k not in marker]
        if missing:
            raise BuildError(f"{path}: not a shard marker (no {', '.join(missing)})")
        if not isinstance(marker["files"], dict):
            raise BuildError(
                f"{path}: lists no chunk checksums (made by an older alfredfc); delete it and rerun "
                "that shard's build command"
            )
        return marker


def _empty(name: str) -> np.ndarray:
    """A region array of a chunk without pairs (never read: no pair selects a row of it)."""
    return np.zeros((0, *REGIONS[name].shape) if name in REGIONS else (0,), np.float32)
