"""What several test modules share, imported as ``from helpers import ...`` (never from another test module or
from conftest): the test builds' arguments, a pool of sampling candidates, and a tiny dataset written by the
format's own writers."""

from __future__ import annotations

import base64
import dataclasses
import html.parser
import json
import os
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from alfredfc.alfred.walk import EpisodeScan, walk_episodes
from alfredfc.boxes import box_geometry, box_iou
from alfredfc.dataset.format import (
    FORMAT_VERSION,
    MANIFEST,
    PAIR_FIELDS,
    PAIRS,
    REGIONS,
    REJECTS,
    image_files,
    output_files,
)
from alfredfc.dataset.io import (
    file_checksums,
    read_jsonl,
    write_bytes_atomic,
    write_json_atomic,
    write_jsonl_atomic,
    write_npy_atomic,
)
from alfredfc.paths import RECIPES_DIR
from alfredfc.recipe import recipe_dict
from alfredfc.recipe.build import BuildRecipe
from alfredfc.stages.assemble import split_and_sample
from alfredfc.stages.samples import PairCandidates

SYNTH_EPISODES = 20
SYNTH_SEED = 7
TESTS = Path(__file__).resolve().parent  # tests/ (its subfolders mirror the alfredfc package)
REPO = TESTS.parent
FIXTURES = TESTS / "fixtures"
VENDORED_JSON = FIXTURES / "alfred-json" / "json_2.1.0"  # nine real trajectory files, on every machine
SHARED = REPO.parent / "shared"  # the real data beside the checkout, where it is


def shared_marks(relative: str) -> list:
    """The marks of a test that reads ../shared/RELATIVE: ``needs_shared`` (``pytest -m "not needs_shared"`` leaves
    it out) and a skip where that path is not beside the checkout."""
    return [
        pytest.mark.needs_shared,
        pytest.mark.skipif(
            not (SHARED / relative).exists(), reason=f"../shared/{relative} is not beside this checkout"
        ),
    ]


def needs_shared(relative: str):
    """``shared_marks`` as a decorator."""

    def mark(test):
        for one in shared_marks(relative):
            test = one(test)
        return test

    return mark


def build_args(root: Path, out: Path, *extra: str) -> list[str]:
    """`alfredfc build` arguments of the test builds: the demo recipe (oracle regions, random-init head)."""
    return [
        "build",
        "--alfred-root",
        str(root),
        "--out",
        str(out),
        "--recipe",
        str(RECIPES_DIR / "demo.toml"),
        "--set",
        "split.sizes.train=60",
        "--set",
        "split.sizes.val=16",
        "--set",
        "split.sizes.test=24",
        *extra,
    ]


# ---------------------------------------------------------------- short training runs

# a tiny model, one seed: it learns the tiny dataset's label prior fast at this lr
TINY_TRAIN_FLAGS = (
    "--eval-every",
    "20",
    "--hidden",
    "64",
    "--layers",
    "2",
    "--heads",
    "4",
    "--context-regions",
    "4",
    "--lr",
    "2e-3",
    "--max-tokens",
    "16",
    "--seeds",
    "1",
)


def quick_train_args(data: Path, run_dir: Path, context_regions: int = 4) -> list[str]:
    """`alfredfc train` arguments of a 4-step run of a small model (evaluated at steps 2 and 4, one seed): for the
    tests of what reads a trained run, not of the training itself."""
    return [
        "train",
        str(data),
        "--run-dir",
        str(run_dir),
        "--steps",
        "4",
        "--eval-every",
        "2",
        "--hidden",
        "32",
        "--heads",
        "4",
        "--context-regions",
        str(context_regions),
        "--seeds",
        "1",
    ]


# ---------------------------------------------------------------- sampling candidates

POOL_OBJECTS = ("Apple", "Mug", "Book", "CellPhone", "Pencil", "Vase")
POOL_RECEPTACLES = ("CounterTop", "Desk", "Shelf", "SinkBasin", "Sofa")


def make_pool(
    n_pairs: int, seed: int = 0, split_of=lambda i: "train", scene_of=lambda i: 1 + i % 7, instructions: int = 3
) -> list[PairCandidates]:
    """Pairs with random region IoUs (some positive, many negative, some in the unused band)."""
    rng = np.random.default_rng(seed)
    pairs, next_row = [], 0
    for index in range(n_pairs):
        frames = []
        for _ in range(2):
            n = int(rng.integers(4, 16))
            ious = rng.choice([0.0, 0.05, 0.2, 0.3, 0.45, 0.69, 0.7, 0.85], size=n)
            ious[0] = 0.9  # at least one clear hit per frame
            frames += [np.arange(next_row, next_row + n), ious]
            next_row += n
        split = split_of(index)
        pairs.append(
            PairCandidates(
                pair_index=index,
                episode=f"{split}/pick_and_place_simple-x-{index}/trial_{index:04d}",
                alfred_split=split,
                scene=scene_of(index),
                object_type=POOL_OBJECTS[index % len(POOL_OBJECTS)],
                receptacle_type=POOL_RECEPTACLES[(index // 2) % len(POOL_RECEPTACLES)],
                instructions=tuple((k, f"put object {index} away, version {k}") for k in range(instructions)),
                target_rows=frames[0],
                target_ious=frames[1],
                destination_rows=frames[2],
                destination_ious=frames[3],
            )
        )
    return pairs


# ---------------------------------------------------------------- a tiny dataset with a planted signal

OBJECTS = ["Apple", "Mug", "Book", "Pencil", "SoapBar", "Kettle"]
RECEPTACLES = ["DiningTable", "Shelf", "SinkBasin", "Drawer", "Sofa"]
TEMPLATES = ["put the {o} on the {r}", "move a {o} to the {r}", "take the {o} and place it in the {r}"]
FRAME = 300


def _box(rng) -> list[float]:
    x1, y1 = (float(v) for v in rng.integers(0, 200, 2))
    return [x1, y1, x1 + float(rng.integers(20, 100)), y1 + float(rng.integers(20, 100))]


def write_tiny_dataset(
    root: Path, seed: int, pairs=(40, 12, 12), regions_per_frame=6, feature_dim=1024, noise=0.6
) -> Path:
    """A finished build of ``pairs`` (ALFRED train pairs for train, for val, valid_seen pairs for test) with a planted
    signal: a region's feature is its class's prototype plus noise, and each instruction names the target's and the
    destination's classes. Written as a build writes it: regions/ by the format's arrays, pairs.jsonl by its fields,
    the splits and samples by the build's own sampler (the default recipe's rules), the manifest last with the
    sha256 of every file; ``alfredfc validate`` finds nothing wrong with it."""
    rng = np.random.default_rng(seed)
    classes = OBJECTS + RECEPTACLES
    prototypes = rng.normal(size=(len(classes), feature_dim)).astype(np.float32)
    arrays = {name: [] for name in REGIONS}
    lines, row = [], 0
    alfred_splits = ["train"] * (pairs[0] + pairs[1]) + ["valid_seen"] * pairs[2]
    for index, alfred_split in enumerate(alfred_splits):
        obj, rec = int(rng.choice(len(OBJECTS))), len(OBJECTS) + int(rng.choice(len(RECEPTACLES)))
        scene = 1 + index % 30
        episode = (
            f"{alfred_split}/pick_and_place_simple-{classes[obj]}-None-{classes[rec]}-{scene}/"
            f"trial_T20190901_{index:06d}"
        )
        spans, truth_boxes = [], []
        for frame, truth in enumerate((obj, rec)):
            others = [c for c in range(len(classes)) if c != truth]
            frame_classes = [truth, *rng.choice(others, regions_per_frame - 1, replace=False)]
            boxes = [_box(rng)]  # the ground truth first, then clear misses of it (IoU <= 0.3)
            while len(boxes) < regions_per_frame:
                box = _box(rng)
                if box_iou(np.array([box]), np.array([boxes[0]]))[0, 0] <= 0.3:
                    boxes.append(box)
            truth_boxes.append(boxes[0])
            iou = box_iou(np.array(boxes), np.array([boxes[0]]))[:, 0]
            geometry = box_geometry(np.array(boxes), FRAME, FRAME)
            scores = np.sort(rng.uniform(0.3, 1.0, regions_per_frame))[::-1]  # stored in descending score order
            for rank, position in enumerate(rng.permutation(regions_per_frame)):
                arrays["features"].append(prototypes[frame_classes[position]] + noise * rng.normal(size=feature_dim))
                arrays["boxes"].append(boxes[position])
                arrays["geometry"].append(geometry[position])
                arrays["scores"].append(scores[rank])
                arrays["classes"].append(frame_classes[position])
                arrays["pair_index"].append(index)
                arrays["frame"].append(frame)
                arrays["iou"].append(iou[position])
            spans.append([row, row + regions_per_frame])
            row += regions_per_frame
        images = image_files(index, ".jpg")
        for frame, relative in images.items():
            pixels = np.full((FRAME, FRAME, 3), 40 * (index % 6), np.uint8)
            ok, encoded = cv2.imencode(".jpg" if frame == "target" else ".png", pixels)
            assert ok
            write_bytes_atomic(root / relative, encoded.tobytes())
        texts = [t.format(o=classes[obj], r=classes[rec]) for t in rng.permutation(TEMPLATES)[:2]]
        lines.append(
            {
                "pair_index": index,
                "episode": episode,
                "placement": 0,
                "alfred_split": alfred_split,
                "scene": scene,
                "object_type": classes[obj],
                "receptacle_type": classes[rec],
                "target_image": "000000001.jpg",
                "destination_image": "000000009.jpg",
                "target_box": truth_boxes[0],
                "destination_box": truth_boxes[1],
                "mask_method": "replay",
                "mask_confidence": 1.0,
                "mask_uncertain": False,
                "target_regions": spans[0],
                "destination_regions": spans[1],
                "instructions": [{"repeat_idx": i, "text": t} for i, t in enumerate(texts)],
                "images": images,
            }
        )
    assert [list(line) for line in lines] == [list(PAIR_FIELDS)] * len(lines)  # every field of the format, in order
    for name, values in arrays.items():
        write_npy_atomic(root / REGIONS[name].file, np.asarray(values, dtype=REGIONS[name].dtype_of("float32")))
    write_jsonl_atomic(root / PAIRS, lines)
    write_jsonl_atomic(root / REJECTS, [])
    # every pair gives 2 positives (one per instruction) and as many negatives: sizes the splits can fill
    defaults = BuildRecipe()
    sizes = {"train": 4 * pairs[0], "val": 4 * pairs[1], "test": 4 * pairs[2]}
    recipe = dataclasses.replace(defaults, seed=seed, split=dataclasses.replace(defaults.split, sizes=sizes))
    result = split_and_sample(root, lines, recipe.split, recipe.samples, recipe.seed)
    write_json_atomic(
        root / MANIFEST,
        {
            "name": "tiny-alfred-fc",
            "version": "0",
            "format_version": FORMAT_VERSION,
            "created_by": "tests/helpers.py",
            "recipe": recipe_dict(recipe),
            "seed": seed,
            "source": {"root": "planted", "fingerprint": f"seed {seed}", "episodes": len(lines)},
            "detector": {"name": "planted prototypes"},
            "features_dtype": "float32",
            "counts": result.counts,
            "shortfalls": result.shortfalls,
            "files": file_checksums(root, output_files(root)),
        },
    )
    return root


# ---------------------------------------------------------------- reading alfredfc report's page


class Page(html.parser.HTMLParser):
    """Section ids, image sources, script tags and the text of a page."""

    def __init__(self, text: str):
        super().__init__()
        self.sections, self.images, self.scripts, self.text, self.meta = [], [], 0, [], []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "section":
            self.sections.append(attrs["id"])
        elif tag == "img":
            self.images.append(attrs["src"])
        elif tag == "script":
            self.scripts += 1
        elif tag == "meta":
            self.meta.append(attrs)

    def handle_data(self, data):
        self.text.append(data)


def decode_data_uri(src: str) -> np.ndarray | None:
    header, _, data = src.partition(",")
    assert header in ("data:image/png;base64", "data:image/jpeg;base64"), src[:40]
    return cv2.imdecode(np.frombuffer(base64.b64decode(data), np.uint8), cv2.IMREAD_COLOR)


# Two float32 runs of one detector differ by the order of their sums: oneDNN picks its kernels by CPU kind and batch
# size. Each run lies within 1.6e-6 of the feature scale (a frame's largest fc6 value), 1.1e-3 px of a box and 7e-6
# of a score from the float64 result (bench/bench_float_noise.py; docs/results.md, "Float noise of the detect
# stage"); batched against one frame at a time, test_detect's frames differ by up to 1.2e-5 of the scale (the boxes'
# own noise moves the pooled features), and an element near zero can be 0.4% off in relative terms: so features are
# compared against their scale, never element by element. The tolerances are 7-20x those figures; a wrong box,
# pooling level or resize moves them by the scale itself. Classes are compared exactly.
FEATURE_NOISE = 1e-4  # of the frame's feature scale
BOX_NOISE_PX = 2e-2
SCORE_NOISE = 5e-5


def lying_image(data: bytes, width: int, height: int) -> bytes:
    """The PNG or JPEG file ``data`` with its header (PNG's IHDR, its CRC mended; JPEG's baseline SOF0) claiming
    ``width`` x ``height``, its pixel data unchanged: the few kilobytes of a damaged or hostile frame."""
    if data.startswith(b"\x89PNG"):
        header = data[12:16] + struct.pack(">II", width, height) + data[24:29]
        return data[:12] + header + struct.pack(">I", zlib.crc32(header)) + data[33:]
    sof = data.index(b"\xff\xc0")
    return data[: sof + 5] + struct.pack(">HH", height, width) + data[sof + 9 :]


# ---------------------------------------------------------------- synthetic trajectories in ALFRED's schema

APPLE, KNIFE, DESK, FRIDGE = (
    "Apple|+01.00|+00.90|-02.00",
    "ButterKnife|+00.50|+00.90|-01.00",
    "Desk|-00.87|-00.01|-02.44",
    "Fridge|+02.00|+00.00|-03.00",
)
SLICE = APPLE + "|AppleSliced_3"
SIMPLE = [("PickupObject", APPLE, None, (10, 20, 30, 40)), ("PutObject", APPLE, DESK, (50, 60, 120, 90))]


def rect_rle(x1, y1, x2, y2):
    """Runs of the rectangle columns x1..x2-1, rows y1..y2-1 (one run per row)."""
    return [[row * 300 + x1, x2 - x1] for row in range(y1, y2)]


def make_traj(
    interactions, sliced=False, target="Apple", parent="Desk", task_type="pick_and_place_simple", anns=2, mrecep=""
):
    """A trajectory with a MoveAhead (1 frame) between interactions; interactions own 15 frames (5 before, 10 after).

    ``interactions``: (action, objectId, receptacleObjectId or None, (x1, y1, x2, y2) mask rectangle)."""
    low_actions, low_counts = [], []
    for action, object_id, receptacle_id, rect in interactions:
        low_actions.append(
            {
                "api_action": {"action": "MoveAhead"},
                "discrete_action": {"action": "MoveAhead_25", "args": {}},
                "high_idx": 0,
            }
        )
        low_counts.append(1)
        api = {"action": action, "objectId": object_id}
        if receptacle_id:
            api["receptacleObjectId"] = receptacle_id
        x1, y1, x2, y2 = rect
        args = {"bbox": [x1, y1 + 1, x2 - 1, y2], "mask": rect_rle(*rect), "point": [(x1 + x2) // 2, (y1 + y2) // 2]}
        low_actions.append({"api_action": api, "discrete_action": {"action": action, "args": args}, "high_idx": 1})
        low_counts.append(15)
    images = [
        {"high_idx": 0, "image_name": "%09d.png" % k, "low_idx": low}
        for k, low in enumerate(low for low, count in enumerate(low_counts) for _ in range(count))
    ]
    return {
        "images": images,
        "pddl_params": {
            "object_sliced": sliced,
            "object_target": target,
            "parent_target": parent,
            "mrecep_target": mrecep,
            "toggle_target": "",
        },
        "plan": {"high_pddl": [], "low_actions": low_actions},
        "scene": {"scene_num": 307, "floor_plan": "FloorPlan307"},
        "task_id": "trial_T0",
        "task_type": task_type,
        "turk_annotations": {
            "anns": [
                {
                    "assignment_id": "a",
                    "task_desc": f"move the apple {k}",
                    "high_descs": ["go", "take"],
                    "votes": [1, 1],
                }
                for k in range(anns)
            ]
        },
    }


def write_traj(root, split, task_dir, trial_dir, traj):
    path = Path(root) / split / task_dir / trial_dir / "traj_data.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(traj if isinstance(traj, str) else json.dumps(traj))
    return path


# ---------------------------------------------------------------- planted faults: an episode's files


def raw_frame(scan: EpisodeScan, index: int) -> Path:
    return scan.traj_path.parent / "raw_images" / f"{index:09d}.jpg"


def augmented_traj(scan: EpisodeScan) -> Path:
    return scan.traj_path.parent / "augmented_traj_data.json"


def assert_every_episode_accounted_for(root: Path, out: Path, splits) -> None:
    """Each episode folder of ``root`` is in exactly one of pairs.jsonl and the scan/extract rejects."""
    folders = [s.episode_id for s in walk_episodes(root, splits, check_frames=False)]
    pairs = [p["episode"] for p in read_jsonl(out / "pairs.jsonl")]
    rejects = [r["episode"] for r in read_jsonl(out / "rejects.jsonl") if r["stage"] in ("scan", "extract")]
    assert sorted(pairs + rejects) == sorted(folders)


def cli_environment() -> dict:
    """The environment of an ``alfredfc`` subprocess: this checkout first on the path, two threads."""
    return {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
        "OMP_NUM_THREADS": "2",
    }


def real_trials_plus_build(out: Path) -> list[str]:
    """The argv of a build of ../shared/alfred-real-pixels through the six placement task types (the demo recipe)."""
    from alfredfc.alfred.pairs import PLACEMENT_TASK_TYPES

    six = json.dumps(list(PLACEMENT_TASK_TYPES))
    root, recipe = SHARED / "alfred-real-pixels", REPO / "recipes" / "demo.toml"
    return ["build", "--alfred-root", str(root), "--out", str(out), "--recipe", str(recipe)] + [
        "--set",
        f"source.task_types={six}",
        "--threads",
        "2",
    ]
