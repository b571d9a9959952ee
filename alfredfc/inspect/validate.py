"""``alfredfc validate``: every way a finished output can be wrong, listed, instead of stopping at the first.

Each check returns problems as ``"<file>[:line]: what is wrong"`` strings. The checks re-derive what the build
promises (checksums, schema, labels from IoUs and the recipe's thresholds, IoUs from boxes, balance, disjoint
splits, no ALFRED-train episode in test, finite features of the right shape, region rows in range) from the files
alone, so they also catch a hand-edited or truncated copy.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from alfredfc.alfred.records import FRAME_SIZE
from alfredfc.boxes import box_iou
from alfredfc.dataset.format import (
    DETECTED_MASK,
    ESTIMATED_MASK,
    FEATURE_DTYPES,
    FRAMES,
    MANIFEST_KEYS,
    MASK_METHODS,
    OPTIONAL_PAIR_FIELDS,
    PAIR_FIELDS,
    PAIRS,
    REGIONS,
    REJECTS,
    REPLAY_MASK,
    SAMPLE_FIELDS,
    SPLITS,
    load_region_array,
    read_manifest,
    sample_pair_index,
    samples_file,
    signed_files,
)
from alfredfc.dataset.io import file_checksums, read_jsonl
from alfredfc.dataset.kinds import POSITIVE_KIND, SAMPLE_KINDS, negative_counts
from alfredfc.environment import version_differences
from alfredfc.errors import DatasetError
from alfredfc.recipe.build import GROUP_BY, UNCERTAIN_POLICIES, SampleConfig
from alfredfc.stages.label import other_referent, region_labels
from alfredfc.stages.mask import is_uncertain
from alfredfc.stages.samples import sample_id, sample_labels
from alfredfc.stages.split import group_key

IOU_TOLERANCE = 1e-4
CHUNK_ROWS = 65536


def _type_ok(value, expected) -> bool:
    if expected is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if expected is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, expected)


def check_schema(where: str, row, fields: dict, optional: dict | None = None) -> list[str]:
    if not isinstance(row, dict):
        return [f"{where}: not a JSON object"]
    optional = optional or {}
    problems = [f"{where}: missing field {name!r}" for name in fields if name not in row]
    problems += [f"{where}: unexpected field {name!r}" for name in row if name not in fields and name not in optional]
    problems += [
        f"{where}: {name!r} should be {expected.__name__}, got {row[name]!r}"
        for name, expected in {**fields, **optional}.items()
        if name in row and not _type_ok(row[name], expected)
    ]
    return problems


def check_files(out: Path, manifest: dict, present: dict[str, str] | None = None) -> list[str]:
    """Every file the manifest lists exists with its sha256; no file is there that it does not list.
    ``present`` (relative path -> sha256) defaults to every file of a build."""
    listed = manifest.get("files")
    if not isinstance(listed, dict):
        return ["manifest.json: 'files' is missing or not an object"]
    present = file_checksums(out, signed_files(out)) if present is None else present
    problems = []
    for relative, digest in sorted(listed.items()):
        if relative not in present:
            problems.append(f"{relative}: listed in the manifest but missing")
        elif present[relative] != digest:
            problems.append(f"{relative}: sha256 differs from the manifest (the file was changed)")
    problems += [f"{relative}: present but not listed in the manifest" for relative in sorted(present.keys() - listed)]
    return problems


def _load_regions(out: Path, manifest: dict) -> tuple[dict[str, np.ndarray], list[str]]:
    """The regions/ arrays of the format that load, and what is wrong with their rows, shape, dtype and values."""
    arrays, problems = {}, []
    for name, spec in REGIONS.items():
        try:
            arrays[name] = load_region_array(out, name)
        except DatasetError:
            problems.append(f"{spec.file}: missing")
        except (ValueError, OSError) as error:  # truncated, not an .npy, or pickled
            problems.append(f"{spec.file}: cannot be read as .npy ({error})")
    lengths = {name: array.shape[0] if array.ndim else -1 for name, array in arrays.items()}
    expected_rows = Counter(lengths.values()).most_common(1)[0][0] if lengths else 0
    feature_dtype = _feature_dtype(manifest)
    for name, array in list(arrays.items()):
        spec = REGIONS[name]
        shape = (expected_rows, *spec.shape)
        if array.shape != shape:
            problems.append(f"{spec.file}: shape {array.shape}, expected {shape}")
            del arrays[name]
        elif spec.dtype is None and not feature_dtype:
            if array.dtype not in [np.dtype(dtype) for dtype in FEATURE_DTYPES]:
                problems.append(f"{spec.file}: dtype {array.dtype}, expected one of {', '.join(FEATURE_DTYPES)}")
        elif array.dtype != spec.dtype_of(feature_dtype):
            problems.append(f"{spec.file}: dtype {array.dtype}, expected {spec.dtype_of(feature_dtype)}")
    for name, array in arrays.items():
        if REGIONS[name].floating and not _all_finite(array):
            problems.append(f"{REGIONS[name].file}: holds NaN or infinite values")
    if "frame" in arrays and not np.isin(arrays["frame"], tuple(range(len(FRAMES)))).all():
        problems.append("regions/frame.npy: values other than 0 (target) and 1 (destination)")
    if "iou" in arrays and ((arrays["iou"] < 0) | (arrays["iou"] > 1)).any():
        problems.append("regions/iou.npy: IoU outside [0, 1]")
    if "boxes" in arrays:
        boxes = np.asarray(arrays["boxes"])
        if ((boxes < 0) | (boxes > FRAME_SIZE)).any() or (boxes[:, 2:] < boxes[:, :2]).any():
            problems.append(f"regions/boxes.npy: boxes outside the {FRAME_SIZE}x{FRAME_SIZE} frame or with x2<x1/y2<y1")
    return arrays, problems


def _feature_dtype(manifest: dict) -> str | None:
    return manifest.get("features_dtype")


def _all_finite(array: np.ndarray) -> bool:
    return all(np.isfinite(array[start : start + CHUNK_ROWS]).all() for start in range(0, len(array), CHUNK_ROWS))


def _range_ok(value) -> bool:
    return (
        isinstance(value, list)
        and len(value) == 2
        and all(_type_ok(v, int) for v in value)
        and 0 <= value[0] <= value[1]
    )


def check_pairs(out: Path, pairs: list[dict], arrays: dict[str, np.ndarray]) -> list[str]:
    """Schema of each pair, its images on disk, and its region ranges against regions/ (rows, frame, IoU)."""
    problems, covered = [], []
    rows = len(arrays["pair_index"]) if "pair_index" in arrays else None
    for line, pair in enumerate(pairs, start=1):
        where = f"{PAIRS}:{line}"
        found = check_schema(where, pair, PAIR_FIELDS, OPTIONAL_PAIR_FIELDS)
        problems += found
        if found:
            continue
        if pair["pair_index"] != line - 1:
            problems.append(f"{where}: pair_index {pair['pair_index']}, expected {line - 1} (line order)")
        if "referent_boxes" in pair and not _boxes_ok(pair["referent_boxes"]):
            problems.append(f"{where}: referent_boxes {pair['referent_boxes']!r} is not a list of boxes in the frame")
        for frame in FRAMES:
            relative = pair["images"].get(frame)
            if not isinstance(relative, str) or not (out / relative).is_file():
                problems.append(f"{where}: {frame} image {relative!r} missing")
            box = pair[f"{frame}_box"]
            if len(box) != 4 or not all(_type_ok(v, float) for v in box):
                problems.append(f"{where}: {frame}_box {box!r} is not 4 numbers")
                continue
            span = pair[f"{frame}_regions"]
            if not _range_ok(span) or (rows is not None and span[1] > rows):
                problems.append(f"{where}: {frame}_regions {span!r} is not a [start, stop) range within {rows} rows")
                continue
            covered.append(tuple(span))
            problems += _check_region_rows(where, frame, pair, span, arrays)
        for k, instruction in enumerate(pair["instructions"]):
            if not (
                isinstance(instruction, dict)
                and _type_ok(instruction.get("repeat_idx"), int)
                and isinstance(instruction.get("text"), str)
            ):
                problems.append(f"{where}: instructions[{k}] is not {{'repeat_idx': int, 'text': str}}")
    keys = Counter((pair.get("episode"), pair.get("placement")) for pair in pairs if isinstance(pair, dict))
    problems += [f"pairs.jsonl: episode {e!r} placement {k} has {n} pairs" for (e, k), n in keys.items() if n > 1]
    if rows is not None and sorted(covered) != _tiling(sorted(covered), rows):
        problems.append(f"pairs.jsonl: region ranges overlap or leave rows of regions/ ({rows} rows) unassigned")
    return problems


def _boxes_ok(boxes) -> bool:
    """``boxes`` is a list of [x1, y1, x2, y2] in the frame, x1 <= x2, y1 <= y2."""
    return isinstance(boxes, list) and all(
        isinstance(box, list)
        and len(box) == 4
        and all(_type_ok(v, float) and 0 <= v <= FRAME_SIZE for v in box)
        and box[0] <= box[2]
        and box[1] <= box[3]
        for box in boxes
    )


def check_masks(pairs: list[dict], mask_recipe: dict) -> list[str]:
    """Each pair's mask confidence against its method and the recipe: replay masks are exact (1.0), the others are
    the recipe's mask.source's (an output built before the key: the estimate), a pair is flagged mask_uncertain
    exactly when below mask.min_confidence, and none is when uncertain pairs are rejected."""
    problems = []
    threshold, policy = mask_recipe.get("min_confidence"), mask_recipe.get("uncertain")
    if not _type_ok(threshold, float) or policy not in UNCERTAIN_POLICIES:
        return [f"manifest.json: recipe mask.min_confidence {threshold!r} / mask.uncertain {policy!r} not usable"]
    source = mask_recipe.get("source", "estimate")
    unreplayed = DETECTED_MASK if source == "detector" else ESTIMATED_MASK
    for line, pair in enumerate(pairs, start=1):
        where = f"{PAIRS}:{line}"
        if not isinstance(pair, dict) or check_schema(where, pair, PAIR_FIELDS, OPTIONAL_PAIR_FIELDS):
            continue  # reported by check_pairs
        method, confidence, flagged = pair["mask_method"], pair["mask_confidence"], pair["mask_uncertain"]
        if method not in MASK_METHODS:
            problems.append(f"{where}: mask_method {method!r} is not one of {', '.join(MASK_METHODS)}")
        elif method not in (REPLAY_MASK, unreplayed):
            problems.append(f"{where}: mask_method {method!r} in a build whose recipe has mask.source {source!r}")
        elif not 0.0 <= confidence <= 1.0 or (method == REPLAY_MASK and confidence != 1.0):
            problems.append(f"{where}: mask_confidence {confidence!r} is not in [0, 1] (1.0 for replay masks)")
        elif flagged != is_uncertain(confidence, threshold):
            problems.append(
                f"{where}: mask_uncertain {flagged} disagrees with mask_confidence {confidence} and "
                f"mask.min_confidence {threshold}"
            )
        elif flagged and policy == "reject":
            problems.append(
                f"{where}: an uncertain mask (confidence {confidence}) kept while mask.uncertain is 'reject'"
            )
    return problems


def _tiling(spans: list[tuple[int, int]], rows: int) -> list[tuple[int, int]]:
    """``spans`` when they tile [0, rows) exactly, else a value that differs from them."""
    position = 0
    for start, stop in spans:
        if start != position:
            return []
        position = stop
    return spans if position == rows else []


def _check_region_rows(where: str, frame: str, pair: dict, span, arrays: dict[str, np.ndarray]) -> list[str]:
    start, stop = span
    problems = []
    code = FRAMES.index(frame)
    if "pair_index" in arrays and (np.asarray(arrays["pair_index"][start:stop]) != pair["pair_index"]).any():
        problems.append(f"{where}: regions/pair_index.npy rows {start}:{stop} are not all {pair['pair_index']}")
    if "frame" in arrays and (np.asarray(arrays["frame"][start:stop]) != code).any():
        problems.append(f"{where}: regions/frame.npy rows {start}:{stop} are not all {code} ({frame})")
    if "scores" in arrays and (np.diff(np.asarray(arrays["scores"][start:stop])) > 0).any():
        problems.append(f"{where}: {frame} regions are not in descending score order")
    if "boxes" in arrays and "iou" in arrays and stop > start:
        expected = box_iou(np.asarray(arrays["boxes"][start:stop]), np.asarray(pair[f"{frame}_box"]))[:, 0]
        bad = np.flatnonzero(np.abs(expected - np.asarray(arrays["iou"][start:stop])) > IOU_TOLERANCE)
        if bad.size:
            problems.append(
                f"{where}: regions/iou.npy rows {[start + int(b) for b in bad[:5]]} disagree with the "
                f"IoU of regions/boxes.npy and the {frame}_box"
            )
    return problems


def check_samples(
    contents_pairs: list[dict], samples: dict[str, list[dict]], arrays: dict[str, np.ndarray], config: SampleConfig
) -> list[str]:
    """Schema, ids, region rows, IoUs and labels of every sample against its pair and the thresholds. A sample's pair
    is that of its target region's row (``sample_pair_index``); its instruction is one of its instruction_episode's
    (every pair of an episode holds the episode's instructions)."""
    pairs = [p for p in contents_pairs if isinstance(p, dict)]
    by_index = {p["pair_index"]: p for p in pairs if isinstance(p.get("pair_index"), int)}
    by_episode = {p["episode"]: p for p in pairs if "episode" in p}
    pair_of_row = np.asarray(arrays["pair_index"]) if "pair_index" in arrays else None
    iou = np.asarray(arrays["iou"]) if "iou" in arrays else None
    boxes = np.asarray(arrays["boxes"]) if "boxes" in arrays else None
    problems, seen_ids, seen_triples, positives = [], set(), set(), Counter()
    for split in SPLITS:
        for line, row in enumerate(samples[split], start=1):
            where = f"{samples_file(split)}:{line}"
            found = check_schema(where, row, SAMPLE_FIELDS)
            problems += found
            if found:
                continue
            pair = (
                by_index.get(sample_pair_index(row, pair_of_row))
                if pair_of_row is not None and 0 <= row["target_region"] < len(pair_of_row)
                else None
            )
            problems += _check_sample(where, split, row, pair, by_episode.get(row["instruction_episode"]), iou, config)
            if pair is not None:
                problems += _check_referent(where, row, pair, boxes, config)
                positives[pair["pair_index"], row["repeat_idx"]] += row["negative_kind"] == POSITIVE_KIND.name
                if positives[pair["pair_index"], row["repeat_idx"]] == config.max_positives_per_instruction + 1:
                    problems.append(
                        f"{where}: a positive beyond samples.max_positives_per_instruction = "
                        f"{config.max_positives_per_instruction} for repeat_idx {row['repeat_idx']} of {row['episode']}"
                    )
            if row["sample_id"] in seen_ids:
                problems.append(f"{where}: sample_id {row['sample_id']} occurs more than once")
            seen_ids.add(row["sample_id"])
            triple = (row["instruction"], row["target_region"], row["destination_region"])
            if triple in seen_triples:
                problems.append(f"{where}: the same (instruction, target, destination) as an earlier sample")
            seen_triples.add(triple)
    return problems


def _check_sample(
    where: str, split: str, row: dict, pair: dict | None, source: dict | None, iou, config: SampleConfig
) -> list[str]:
    if pair is None or source is None:
        return check_sample_row(where, split, row) + [
            (
                f"{where}: target_region {row['target_region']} is not a row of a pair of pairs.jsonl, or "
                f"instruction_episode {row['instruction_episode']} is not in pairs.jsonl"
            )
        ]
    texts = {i.get("repeat_idx"): i.get("text") for i in source["instructions"] if isinstance(i, dict)}
    problems = []
    if pair.get("episode") != row["episode"]:
        problems.append(
            f"{where}: episode {row['episode']}, but its regions are of pair {pair['pair_index']} "
            f"(episode {pair.get('episode')})"
        )
    if texts.get(row["repeat_idx"]) != row["instruction"]:
        problems.append(f"{where}: instruction is not repeat_idx {row['repeat_idx']} of {row['instruction_episode']}")
    in_range = True
    for frame in ("target", "destination"):
        region, span = row[f"{frame}_region"], pair[f"{frame}_regions"]
        if not (_range_ok(span) and span[0] <= region < span[1]):
            problems.append(f"{where}: {frame}_region {region} is outside the pair's {frame} rows {span}")
            in_range = False
        elif iou is not None and abs(float(iou[region]) - row[f"{frame}_iou"]) > IOU_TOLERANCE:
            problems.append(
                f"{where}: {frame}_iou {row[f'{frame}_iou']} but regions/iou.npy row {region} has "
                f"{float(iou[region]):.6f}"
            )
    return check_sample_row(where, split, row, config if in_range else None, pair, source) + problems


def _check_referent(where: str, row: dict, pair: dict, boxes: np.ndarray | None, config: SampleConfig) -> list[str]:
    """The pick-two rule: a target region overlapping one of the pair's ``referent_boxes`` (the target type's other
    object: "two X" names it too) at IoU > negative_iou is never a clear miss of the target (``other_referent``)."""
    referents, region = pair.get("referent_boxes"), row["target_region"]
    if not referents or not _boxes_ok(referents) or boxes is None or not 0 <= region < len(boxes):
        return []  # none known, or reported by check_pairs / _check_sample
    if row["target_iou"] > config.negative_iou or not other_referent(boxes[region], referents, config.negative_iou)[0]:
        return []
    overlap = float(box_iou(np.asarray(boxes[region]).reshape(1, 4), np.asarray(referents, np.float32)).max())
    return [
        (
            f"{where}: target_region {region} (IoU {row['target_iou']:.3f}) is a clear miss of the target in a "
            f"{row['negative_kind']!r} sample, but it overlaps the pair's referent_boxes at IoU {overlap:.3f} > "
            f"samples.negative_iou {config.negative_iou}: the target type's other object is no clear miss (pick two)"
        )
    ]


def check_sample_row(
    where: str,
    split: str,
    row: dict,
    config: SampleConfig | None = None,
    pair: dict | None = None,
    source: dict | None = None,
) -> list[str]:
    """What a schema-valid sample line says of itself: its split, its content-derived id and, with ``config``,
    labels that fit its IoUs and negative kind (an export checks its rows with this too)."""
    problems = []
    if row["split"] != split:
        problems.append(f"{where}: split {row['split']!r} in the {split} file")
    expected_id = sample_id(
        row["episode"],
        row["repeat_idx"],
        row["instruction_episode"],
        row["target_region"],
        row["destination_region"],
        row["negative_kind"],
    )
    if row["sample_id"] != expected_id:
        problems.append(f"{where}: sample_id {row['sample_id']} does not match its content ({expected_id})")
    if config is not None:
        labels = {
            frame: int(region_labels(np.array([row[f"{frame}_iou"]]), config.positive_iou, config.negative_iou)[0])
            for frame in ("target", "destination")
        }
        problems += _check_labels(where, row, labels, config, pair, source)
    return problems


def _check_labels(
    where: str, row: dict, labels: dict[str, int], config: SampleConfig, pair: dict | None, source: dict | None
) -> list[str]:
    """What each negative_kind means (its entry in alfredfc.dataset.kinds) against the labels the IoUs give and,
    when the image pair and the instruction's ``source`` pair are given, against their types (``sample_labels``)."""
    kind, own_instruction = row["negative_kind"], row["instruction_episode"] == row["episode"]
    region_pair = (labels["target"], labels["destination"])
    if kind not in SAMPLE_KINDS:
        return [f"{where}: negative_kind {kind!r} is not one of {', '.join(SAMPLE_KINDS)}"]
    problems = []
    if region_pair not in SAMPLE_KINDS[kind].region_options(config.region_sides()):
        problems.append(
            f"{where}: a {kind!r} sample whose IoUs give region labels {region_pair} "
            f"(samples.region_negative = {config.region_negative!r})"
        )
    types = ""
    if own_instruction:
        expected_y = {region_pair}
    elif pair is not None:
        image_types = (pair["object_type"], pair["receptacle_type"])
        instruction_types = (source["object_type"], source["receptacle_type"])
        expected_y = {sample_labels(region_pair, image_types, instruction_types)}
        types = f" and types {image_types} / instruction types {instruction_types}"
        if not config.partners(image_types, instruction_types):
            problems.append(
                f"{where}: the swapped instruction's episode has types {instruction_types}, not allowed "
                f"onto {image_types} by samples.instruction_partners = {config.instruction_partners!r}"
            )
    else:  # types unknown: a true region may keep its 1, never both sides
        expected_y = {(t, d) for t in {0, region_pair[0]} for d in {0, region_pair[1]} if not (t and d)}
    if (row["y_targ"], row["y_dest"]) not in expected_y or row["y"] != int(row["y_targ"] and row["y_dest"]):
        problems.append(
            f"{where}: labels y_targ={row['y_targ']} y_dest={row['y_dest']} y={row['y']} do not fit "
            f"a {kind!r} sample with IoUs {row['target_iou']:.3f}, {row['destination_iou']:.3f}{types}"
        )
    if own_instruction == SAMPLE_KINDS[kind].swaps_instruction:
        problems.append(f"{where}: a {kind!r} sample with instruction_episode {row['instruction_episode']}")
    return problems


def check_splits(pairs: list[dict], samples: dict[str, list[dict]], manifest: dict, config: SampleConfig) -> list[str]:
    """Balance per split, episodes (and the groups of ``split.group_by``: task folders, scenes) in one split only,
    no ALFRED train in test."""
    by_episode = {p["episode"]: p for p in pairs if isinstance(p, dict) and "episode" in p}
    problems, owner, group_owner = [], {}, {}
    group_by = (manifest.get("recipe") or {}).get("split", {}).get("group_by", "episode")  # before: episodes
    for split in SPLITS:
        rows = [r for r in samples[split] if isinstance(r, dict) and "y" in r and "episode" in r]
        positives = sum(1 for r in rows if r["y"] == 1)
        if len(rows) - positives != round(positives * config.balance_ratio):
            problems.append(
                f"samples/{split}.jsonl: {positives} positives and {len(rows) - positives} negatives, "
                f"not {config.balance_ratio:g} negatives per positive"
            )
        for r in rows:
            for episode in {r["episode"], r.get("instruction_episode")} - {None}:
                if owner.setdefault(episode, split) != split:
                    problems.append(f"samples/{split}.jsonl: episode {episode} is also in {owner[episode]}")
                    owner[episode] = split  # report each crossing once
                pair = by_episode.get(episode)
                if pair is None:
                    continue
                if split == "test" and pair["alfred_split"] == "train":
                    problems.append(f"samples/test.jsonl: episode {episode} comes from ALFRED train")
                if group_by not in GROUP_BY or group_by == "episode":
                    continue
                group = group_key(group_by, episode, pair["scene"])
                if group_owner.setdefault(group, split) != split:
                    name = f"task folder {group}" if group_by == "task" else group
                    problems.append(f"samples/{split}.jsonl: {name} is also in {group_owner[group]}")
                    group_owner[group] = split
    problems += _check_counts(manifest, samples)
    return sorted(set(problems), key=problems.index)


def _check_counts(manifest: dict, samples: dict[str, list[dict]]) -> list[str]:
    """The manifest's per-split counts (samples, positives, negatives, per negative kind) against the files."""
    counts = manifest.get("counts")
    if not isinstance(counts, dict):
        return ["manifest.json: 'counts' is missing or not an object"]
    problems = []
    for split in SPLITS:
        rows = [r for r in samples[split] if isinstance(r, dict)]
        positives = sum(1 for r in rows if r.get("y") == 1)
        actual = {
            "samples": len(rows),
            "positives": positives,
            "negatives": len(rows) - positives,
            **negative_counts(r.get("negative_kind") for r in rows),
        }
        recorded = counts.get(split)
        if not isinstance(recorded, dict) or "samples" not in recorded:
            problems.append(f"manifest.json: counts[{split!r}] is not an object with 'samples'")
            continue
        problems += [
            f"manifest.json: counts[{split!r}][{key!r}] is {recorded[key]!r}, the file has {value}"
            for key, value in actual.items()
            if key in recorded and recorded[key] != value
        ]
    return problems


def check_coverage(out: Path, manifest: dict, pairs: list[dict]) -> list[str]:
    """Every episode the build's scan found is in exactly one of pairs.jsonl and the scan/extract/mask rejects."""
    from alfredfc.stages.rejects import coverage_problems

    episodes = (manifest.get("source") or {}).get("episodes")
    rejects, problems = _read_lines(out, REJECTS)
    if problems:
        return problems
    if not _type_ok(episodes, int):
        return ["manifest.json: source.episodes is missing or not an integer"]
    problems = coverage_problems(
        episodes, [p for p in pairs if isinstance(p, dict)], [r for r in rejects if isinstance(r, dict)]
    )
    return [f"{REJECTS}: {problem}" for problem in problems]


def _read_lines(out: Path, relative: str) -> tuple[list[dict] | None, list[str]]:
    """The rows of a line file of the build, or the problem that it is missing or not JSON lines."""
    if not (out / relative).is_file():
        return None, [f"{relative}: missing"]
    try:
        return read_jsonl(out / relative), []
    except DatasetError as error:
        return None, [f"{relative}: {error}"]


def validate_dataset(out: Path) -> list[str]:
    """Every problem found in ``out``; an empty list means the output is sound."""
    out = Path(out)
    try:
        manifest = read_manifest(out)
    except (FileNotFoundError, ValueError) as error:
        return [f"manifest.json: {error}"]
    problems = [f"manifest.json: missing key {key!r}" for key in MANIFEST_KEYS if key not in manifest]
    return problems + check_files(out, manifest) + check_contents(out, manifest)


def check_contents(out: Path, manifest: dict, coverage: bool = True) -> list[str]:
    """Every check of what the files say, whatever signs them: pairs and their region rows, masks, samples (labels
    against IoUs and thresholds, kinds, joins, the format-3 rules), balance and splits; with ``coverage``, also that
    every scanned episode is accounted for (a shard's scan covers the whole root, so merge checks a shard without)."""
    try:
        config = SampleConfig.of_build((manifest.get("recipe") or {}).get("samples", {}))
    except (TypeError, ValueError) as error:
        return [f"manifest.json: recipe [samples] is not usable ({error})"]
    problems, tables = [], {}
    for relative in [PAIRS] + [samples_file(split) for split in SPLITS]:
        tables[relative], found = _read_lines(out, relative)
        problems += found
    if None in tables.values():
        return problems
    arrays, found = _load_regions(out, manifest)
    problems += found
    pairs = tables[PAIRS]
    samples = {split: tables[samples_file(split)] for split in SPLITS}
    if coverage:
        problems += check_coverage(out, manifest, pairs)
    problems += check_pairs(out, pairs, arrays)
    problems += check_masks(pairs, (manifest.get("recipe") or {}).get("mask", {}))
    problems += check_samples(pairs, samples, arrays, config)
    problems += check_splits(pairs, samples, manifest, config)
    return problems


def refuse_if_invalid(out: Path, action: str) -> None:
    """DatasetError naming the first problem ``validate`` finds (and how many there are): every command that
    rewrites and re-signs a dataset (split, export) runs all of its checks first, not only the checksums."""
    problems = validate_dataset(out)
    if problems:
        raise DatasetError(
            f"{out / problems[0]}"
            + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else "")
            + f": refusing to {action} a dataset that fails validation; `alfredfc validate {out}` "
            "lists every problem"
        )


def environment_notes(out: Path) -> list[str]:
    """Where this machine's package versions differ from the build's (not a problem: byte-identity's premise)."""
    try:
        recorded = read_manifest(Path(out)).get("environment")
    except (OSError, ValueError, AttributeError):
        return []  # validate_dataset reports the manifest itself
    differences = version_differences(recorded)
    if not differences:
        return []
    return [f"{line} (a rebuild here may differ in its last bits)" for line in differences]


def summary(out: Path) -> str:
    """The one line ``validate`` prints for a clean output."""
    counts = {split: len(read_jsonl(Path(out) / samples_file(split))) for split in SPLITS}
    pairs = len(read_jsonl(Path(out) / PAIRS))
    rows = len(load_region_array(out, "iou"))
    return f"{out}: valid: {pairs} pairs, {rows} regions, samples " + " / ".join(
        f"{split} {n}" for split, n in counts.items()
    )
