"""Fuzzing the reader with hypothesis: random mutations of the vendored real traj_data.json files (wrong types,
missing keys, out-of-range indices, bad RLE runs, integers at and past the limits of int32, int64 and uint64, odd
unicode) never raise out of the walk; each episode ends as a pair (whose indices and texts are sound) or as a
reject whose message names its file. Task and trial folders named with any bytes (not valid UTF-8 included) end the
same way, their episode ids and messages written by every writer.

Bounded (a fixed number of examples, derandomised so every run tries the same ones) to stay well under a minute.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import pytest
from helpers import VENDORED_JSON
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from alfredfc.alfred.summary import scan_record
from alfredfc.alfred.walk import walk_episodes
from alfredfc.dataset.io import to_json
from alfredfc.names import is_utf8, printable

VENDORED = VENDORED_JSON
ORIGINALS = sorted(p for p in VENDORED.glob("*/*/*/traj_data.json"))

ODD_TEXT = st.one_of(
    st.sampled_from(
        [
            "\ud83d",
            "ok \udfff",
            "   ",
            "\t\n",
            "",
            "\x00",
            "a\x00b",
            "\u202e",
            "Würfel ✓ 把",
            "../..",
            "000000001.png/",
            "|||",
            "Apple|1|2|3|AppleSliced_1",
        ]
    ),
    st.text(max_size=12),
    st.text(alphabet=st.characters(min_codepoint=0xD800, max_codepoint=0xDFFF), min_size=1, max_size=3),
)
# the frame's limits, then each integer type's limits and one past them (JSON integers have no size of their own)
TYPE_LIMITS = [
    2**31 - 1,
    2**31,
    -(2**31),
    -(2**31) - 1,
    2**32 - 1,
    2**32,
    2**53 + 1,
    2**63 - 1,
    2**63,
    -(2**63),
    -(2**63) - 1,
    2**64 - 1,
    2**64,
    10**30,
    -(10**30),
]
ODD_INT = st.one_of(
    st.sampled_from([-1, 0, 1, 299, 300, 89999, 90000] + TYPE_LIMITS),
    st.integers(-(10**20), 10**20),
    st.integers(-(2**65), 2**65),
)
JSON_VALUE = st.recursive(
    st.none() | st.booleans() | ODD_INT | st.floats(allow_nan=False, allow_infinity=False) | ODD_TEXT,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(ODD_TEXT, inner, max_size=4),
    max_leaves=8,
)
BAD_RUNS = st.one_of(
    st.lists(st.lists(ODD_INT, min_size=0, max_size=3), max_size=4),
    st.lists(st.tuples(st.integers(0, 90000), st.integers(-5, 500)).map(list), max_size=6),
    st.lists(
        st.tuples(
            st.integers(0, 90000) | st.sampled_from(TYPE_LIMITS), st.integers(1, 500) | st.sampled_from(TYPE_LIMITS)
        ).map(list),
        min_size=1,
        max_size=4,
    ),
    JSON_VALUE,
)


def _nodes(value, path=()):
    """Every (path, value) in a JSON document, the root included."""
    yield path, value
    children = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in children:
        yield from _nodes(child, path + (key,))


def _parent(data, path):
    for key in path[:-1]:
        data = data[key]
    return data


@st.composite
def mutated(draw):
    """(the original file, its data after 1-4 mutations, what was done)."""
    original = draw(st.sampled_from(ORIGINALS))
    data = json.loads(original.read_bytes())
    done = []
    for _ in range(draw(st.integers(1, 4))):
        nodes = list(_nodes(data))
        kind = draw(st.sampled_from(["delete", "replace", "int", "text", "runs", "low_idx", "image_name"]))
        if kind == "runs":  # an interaction mask's RLE runs
            paths = [p for p, _ in nodes if p[-1:] == ("mask",)]
        elif kind in ("low_idx", "image_name"):
            paths = [p for p, _ in nodes if p[-1:] == (kind,)]
        elif kind == "int":
            paths = [p for p, v in nodes if isinstance(v, int) and not isinstance(v, bool)]
        elif kind == "text":
            paths = [p for p, v in nodes if isinstance(v, str)]
        else:
            paths = [p for p, _ in nodes if p]
        if not paths:
            continue
        path = draw(st.sampled_from(paths))
        parent = _parent(data, path)
        if kind == "delete":
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(
                {
                    "replace": JSON_VALUE,
                    "int": ODD_INT,
                    "text": ODD_TEXT,
                    "runs": BAD_RUNS,
                    "low_idx": ODD_INT,
                    "image_name": ODD_TEXT,
                }[kind]
            )
        done.append((kind, path))
    return original, data, done


@pytest.mark.slow
@pytest.mark.skipif(not ORIGINALS, reason="tests/fixtures/alfred-json is not in this checkout")
@settings(
    max_examples=400,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(mutated())
def test_mutated_real_files_end_as_a_pair_or_a_reject(case):
    original, data, done = case
    trial, task, split = original.parent.name, original.parent.parent.name, original.parent.parent.parent.name
    with tempfile.TemporaryDirectory() as folder:
        traj = Path(folder) / split / task / trial / "traj_data.json"
        traj.parent.mkdir(parents=True)
        traj.write_text(json.dumps(data))  # ASCII with escapes: a lone surrogate reaches the file as \ud83d
        scans = list(walk_episodes(Path(folder), (split,), (task.split("-")[0],), check_frames=False))
        assert scans, done  # an episode gives a scan per placement (alfred.pairs), or one reject
        for scan in scans:
            event(scan.status)
            if scan.status != "ok":
                assert scan.pair is None and str(traj) in scan.message, (done, scan)
                continue
            pair = scan.pair
            names = pair.episode.image_names
            assert 0 <= pair.target_image_index < pair.destination_image_index < len(names), done
            texts = [a.task_desc for a in pair.episode.annotations]
            assert texts and all(any(c.isalnum() for c in text) for text in texts), done
            to_json(
                {
                    "texts": texts,
                    "object": pair.object_type,
                    "receptacle": pair.receptacle_type,
                    "frames": [pair.target_image, pair.destination_image],
                }
            ).encode("utf-8")  # what the build writes
            for box in (pair.target_box, pair.destination_box):
                assert 0 <= box[0] < box[2] <= 300 and 0 <= box[1] < box[3] <= 300, done


NAME_BYTES = st.binary(min_size=1, max_size=6).filter(lambda b: b"/" not in b and b"\0" not in b)


@pytest.mark.slow
@pytest.mark.skipif(not ORIGINALS, reason="tests/fixtures/alfred-json is not in this checkout")
@settings(max_examples=60, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(ORIGINALS), NAME_BYTES, NAME_BYTES)
def test_folders_named_with_any_bytes_end_as_a_pair_or_a_reject(original, task_suffix, trial_suffix):
    task, split = original.parent.parent.name, original.parent.parent.parent.name
    with tempfile.TemporaryDirectory() as folder:
        trial = (
            os.fsencode(folder) + b"/" + split.encode() + b"/" + task.encode() + task_suffix + b"/trial_" + trial_suffix
        )
        os.makedirs(trial)
        with open(trial + b"/traj_data.json", "wb") as f:
            f.write(original.read_bytes())
        scans = list(walk_episodes(Path(folder), (split,), (task.split("-")[0],), check_frames=False))
        name = os.fsdecode(trial)
        assert scans and (is_utf8(name) or len(scans) == 1), scans
        for scan in scans:  # one per placement (alfred.pairs), or the one reject
            event(scan.status)
            assert is_utf8(scan.episode_id) and is_utf8(scan.message), scan  # a UTF-8 file takes them as they are
            assert scan.episode_id == printable(name.removeprefix(folder + "/")), scan
            if not is_utf8(name):
                assert scan.status == "bad_name" and scan.message.startswith(printable(name)), scan
            to_json(scan_record(scan)).encode("utf-8")  # every writer takes the line
