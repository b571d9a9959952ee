"""Make balanced positive/negative samples from the labelled regions of the pairs of ONE split.

A sample is (instruction, target-frame region, destination-frame region) with labels ``y_targ``, ``y_dest`` and
``y = y_targ AND y_dest``. A positive takes an instruction of the pair's own episode and a positive region (IoU >=
``positive_iou``) of each frame. A negative is made by one of the kinds of ``alfredfc.dataset.kinds`` (the
paper's three), each kind in its ``negative_kinds`` proportion:

- ``region``: regions of the same frames with IoU <= ``negative_iou`` replace the candidates ``region_negative``
  names: ``both-candidates`` (the default: a clear miss as target AND destination candidate, so the negative is
  wrong in both modes), or, ours, one of them: ``target``, ``destination``, or ``either`` (one of the two at
  random); a clear miss is labelled 0, a true region 1;
- ``instruction``: the instruction is replaced by one of another episode (the paper's "randomly selected
  samples"); ``instruction_partners`` says which: ``disjoint-types`` (the default) only episodes whose object AND
  receptacle types both differ from the image pair's, so the instruction names neither true region; ours,
  ``other-type-pair``: any episode whose (object type, receptacle type) differs;
- ``both``: the two at once.

Which clear miss a negative takes (``clear_miss``): ``random``, any (the paper names no rule), or, ours,
``area-matched``, the one nearest in box area to the frame's true region first (the next nearest once that one is
used with the instruction), so that a box's size does not tell a clear miss from the true region.

Why every negative is wrong in both modes by default: the paper's counts (TP 453, TN 662, FP 24, FN 233 over
2 x 686 per-mode decisions) give TP + FN = 686 = TN + FP on a balanced test set, so no negative keeps a positive
per-mode label; the ``target`` rule left every region negative's destination true and never showed the
destination mode a wrong region. Each mode is then 50/50 positive.

Labels stay true when the instruction is swapped (``sample_labels``): a swapped instruction that names the image
pair's object type still names its target, so a true target region keeps y_targ = 1 (likewise the receptacle
type and y_dest); an episode with the same type pair would make a positive, which is why it is never a partner.

Regions with IoU between the thresholds are never used, nor, in a pick-two episode, a target-frame region on the
other object of the target type where the replay shows it (``PairCandidates.target_referent``): "two X" names it
too, so it is no clear miss. Samples are spread evenly over instructions: the
instructions of the split are visited in rounds (reshuffled every round), and each visit makes one sample that
uses that instruction; a visit makes a positive or a negative, whichever is further behind its quota, and a
negative of the kind furthest behind its proportion (ties: a kind with a clear-miss destination first, so that at
least a third of the destination candidates are clear misses by default). No
(instruction text, target region, destination region) triple occurs twice.

In a sample line, ``episode`` is the episode of the images, ``instruction_episode`` the episode the instruction
comes from, and ``repeat_idx`` indexes ``instruction_episode``'s annotations.
"""

from __future__ import annotations

import hashlib
import itertools
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from alfredfc.dataset.format import Sample
from alfredfc.dataset.kinds import NEGATIVE_KINDS, POSITIVE_KIND, SampleKind
from alfredfc.recipe.build import SampleConfig
from alfredfc.stages.label import NEGATIVE, POSITIVE, UNUSED, region_labels


@dataclass(frozen=True, eq=False)
class PairCandidates:
    """One image pair as sampling sees it: its instructions and the labelled regions of both frames.

    ``target_rows``/``destination_rows`` are global row indices into ``regions/``; ``*_ious`` their IoU with that
    frame's ground-truth box.
    """

    pair_index: int
    episode: str
    alfred_split: str
    scene: int
    object_type: str
    receptacle_type: str
    instructions: tuple[tuple[int, str], ...]  # (repeat_idx, task_desc)
    target_rows: np.ndarray
    target_ious: np.ndarray
    destination_rows: np.ndarray
    destination_ious: np.ndarray
    # per target row: it lies on another true referent (label.other_referent), so never a clear miss; None: none known
    target_referent: np.ndarray | None = None
    # per row, its box area in pixels (needed by clear_miss = "area-matched"); None: not known
    target_areas: np.ndarray | None = None
    destination_areas: np.ndarray | None = None

    def __post_init__(self) -> None:
        for frame in ("target", "destination"):
            rows, ious = getattr(self, f"{frame}_rows"), getattr(self, f"{frame}_ious")
            if np.ndim(rows) != 1 or np.shape(rows) != np.shape(ious):
                raise ValueError(
                    f"pair {self.pair_index} ({self.episode}): {frame}_rows {np.shape(rows)} and "
                    f"{frame}_ious {np.shape(ious)} must be 1-d of the same length"
                )
        for name, rows in (
            ("target_referent", self.target_rows),
            ("target_areas", self.target_rows),
            ("destination_areas", self.destination_rows),
        ):
            value = getattr(self, name)
            if value is not None and np.shape(value) != np.shape(rows):
                raise ValueError(
                    f"pair {self.pair_index} ({self.episode}): {name} {np.shape(value)} must match "
                    f"{name.split('_')[0]}_rows {np.shape(rows)}"
                )


def sample_id(
    episode: str,
    repeat_idx: int,
    instruction_episode: str,
    target_region: int,
    destination_region: int,
    negative_kind: str,
) -> str:
    """16 hex chars of sha1 over what makes a sample; independent of the split it lands in."""
    key = f"{episode}|{repeat_idx}|{instruction_episode}|{target_region}|{destination_region}|{negative_kind}"
    return hashlib.sha1(key.encode("utf-8")).hexdigest()[:16]


def sample_labels(
    regions: tuple[int, int], image_types: tuple[str, str], instruction_types: tuple[str, str]
) -> tuple[int, int]:
    """(y_targ, y_dest) of a sample: its region labels, each kept only where the instruction's episode has the same
    type on that side as the image pair's (object type for the target, receptacle type for the destination)."""
    return (
        int(regions[0] and image_types[0] == instruction_types[0]),
        int(regions[1] and image_types[1] == instruction_types[1]),
    )


def sample_quotas(size: int, balance_ratio: float) -> tuple[int, int]:
    """(positives, negatives) that make ``size`` samples at ``balance_ratio`` negatives per positive."""
    positives = int(round(size / (1 + balance_ratio)))
    return positives, size - positives


def sample_capacity(pair: PairCandidates, config: SampleConfig) -> int:
    """How many balanced samples the pair supports by itself: its positives plus as many negatives."""
    n_target = int(np.sum(np.asarray(pair.target_ious) >= config.positive_iou))
    n_destination = int(np.sum(np.asarray(pair.destination_ious) >= config.positive_iou))
    per_instruction = min(config.max_positives_per_instruction, n_target * n_destination)
    return int(round(len(pair.instructions) * per_instruction * (1 + config.balance_ratio)))


def make_samples(
    pairs: Sequence[PairCandidates], split: str, size: int, config: SampleConfig, rng: np.random.Generator
) -> tuple[Sample, ...]:
    """Up to ``size`` samples from ``pairs`` (all of one split), balanced, sorted by sample_id.

    Fewer come back when the pairs cannot give more; the caller reports the shortfall.
    """
    frames = [_LabelledPair(pair, config) for pair in sorted(pairs, key=lambda p: (p.episode, p.pair_index))]
    slots = [_Slot(frame, repeat_idx, text) for frame in frames for repeat_idx, text in frame.pair.instructions]
    want_pos, want_neg = sample_quotas(size, config.balance_ratio)
    kinds = _kinds_by_preference(config)
    partners = _instruction_partners(frames, config)
    draw = _Draw(split, partners, config.region_sides(), set(), rng, config.clear_miss == "area-matched")

    made: dict[str, list[Sample]] = {"pos": [], "neg": []}
    quota = {"pos": want_pos, "neg": want_neg}
    exhausted: dict[str, set[int]] = {"pos": set(), "neg": set()}  # slots that can make no more of a label
    kind_counts: Counter = Counter()  # negative kind -> negatives made

    def wanted() -> list[str]:
        """Labels still short of their quota, the one furthest behind first."""
        short = [label for label in ("pos", "neg") if len(made[label]) < quota[label]]
        return sorted(short, key=lambda label: len(made[label]) / quota[label])

    while wanted():
        open_slots = [i for i in range(len(slots)) if any(i not in exhausted[label] for label in wanted())]
        if not open_slots:
            break
        for slot_index in map(int, rng.permutation(open_slots)):  # one round over the instructions
            slot = slots[slot_index]
            for label in wanted():
                if slot_index in exhausted[label]:
                    continue
                if label == "pos":
                    sample = _positive(slot, draw)
                else:
                    sample = _any_negative(kinds, kind_counts, slot, draw)
                if sample is not None:
                    made[label].append(sample)
                    kind_counts[sample.negative_kind] += label == "neg"
                    break
                exhausted[label].add(slot_index)

    positives, negatives = made["pos"], made["neg"]
    keep_pos = min(len(positives), int(round(len(negatives) / config.balance_ratio)))
    keep_neg = min(len(negatives), int(round(keep_pos * config.balance_ratio)))
    kept = positives[:keep_pos] + negatives[:keep_neg]
    return tuple(sorted(kept, key=lambda s: s.sample_id))


class _LabelledPair:
    """A pair's positive and negative regions per frame (unused regions dropped)."""

    def __init__(self, pair: PairCandidates, config: SampleConfig):
        self.pair = pair
        self.regions: dict[tuple[str, int], list[tuple[int, float]]] = {}  # (frame, label) -> [(row, iou)]
        for frame in ("target", "destination"):
            rows = np.asarray(getattr(pair, f"{frame}_rows"), dtype=np.int64)
            ious = np.asarray(getattr(pair, f"{frame}_ious"), dtype=np.float64)
            labels = region_labels(ious, config.positive_iou, config.negative_iou)
            if frame == "target" and pair.target_referent is not None:
                labels[np.asarray(pair.target_referent, bool) & (labels == NEGATIVE)] = UNUSED
            self.regions[frame, 1] = [(int(r), float(v)) for r, v, lab in zip(rows, ious, labels) if lab == POSITIVE]
            self.regions[frame, 0] = [(int(r), float(v)) for r, v, lab in zip(rows, ious, labels) if lab == 0]
            if config.clear_miss == "area-matched":
                self.regions[frame, 0] = _nearest_in_area(self.regions[frame, 0], pair, frame, labels, ious)
        self.max_positives = config.max_positives_per_instruction
        self.positives_made: dict[int, int] = {}  # repeat_idx -> positives made with it

    @property
    def has_positives(self) -> bool:
        return bool(self.regions["target", 1]) and bool(self.regions["destination", 1])

    @property
    def types(self) -> tuple[str, str]:
        return self.pair.object_type, self.pair.receptacle_type


def _nearest_in_area(misses: list, pair: PairCandidates, frame: str, labels: np.ndarray, ious: np.ndarray) -> list:
    """``misses`` (row, iou) ordered by how far each box's area is from the true region's (the positive of highest
    IoU), as a ratio either way; ties by row. Unchanged when the frame has no positive (it gives no sample)."""
    areas = getattr(pair, f"{frame}_areas")
    if areas is None:
        raise ValueError(f"pair {pair.pair_index} ({pair.episode}): clear_miss = 'area-matched' needs box areas")
    areas = np.maximum(np.asarray(areas, np.float64), 1.0)
    if not misses or not np.any(labels == POSITIVE):
        return misses
    truth = areas[np.argmax(np.where(labels == POSITIVE, ious, -1.0))]
    rows = np.asarray(getattr(pair, f"{frame}_rows"), np.int64)
    distance = dict(zip(rows.tolist(), np.abs(np.log(areas / truth)).tolist()))
    return sorted(misses, key=lambda miss: (distance[miss[0]], miss[0]))


@dataclass(frozen=True, eq=False)
class _Slot:
    """One instruction of an image pair: each visit of it makes one sample that uses its text."""

    frame: _LabelledPair
    repeat_idx: int
    text: str


@dataclass(frozen=True, eq=False)
class _Draw:
    """What every draw of one split's sampling shares: the split, the image pairs an instruction's (object type,
    receptacle type) may be swapped onto, the one-miss region options (``SampleConfig.region_sides``), the
    (instruction text, target row, destination row) triples used so far (grows), the generator, and whether clear
    misses are taken nearest in area first (``clear_miss = "area-matched"``)."""

    split: str
    partners: dict[tuple[str, str], list[_LabelledPair]]
    sides: tuple[tuple[int, int], ...]
    used: set[tuple[str, int, int]]
    rng: np.random.Generator
    nearest_first: bool = False


def _instruction_partners(
    frames: list[_LabelledPair], config: SampleConfig
) -> dict[tuple[str, str], list[_LabelledPair]]:
    """For each (object type, receptacle type) of an instruction: the image pairs it may be swapped onto."""
    usable = [f for f in frames if f.has_positives]
    return {types: [f for f in usable if config.partners(f.types, types)] for types in {f.types for f in frames}}


def _positive(slot: _Slot, draw: _Draw) -> Sample | None:
    frame = slot.frame
    if frame.positives_made.get(slot.repeat_idx, 0) >= frame.max_positives:
        return None
    choice = _pick_regions(frame, (1, 1), slot.text, draw)
    if choice is None:
        return None
    frame.positives_made[slot.repeat_idx] = frame.positives_made.get(slot.repeat_idx, 0) + 1
    return _make_sample(frame, slot, choice, (1, 1), POSITIVE_KIND, draw)


def _kinds_by_preference(config: SampleConfig) -> list[tuple[SampleKind, float]]:
    """The kinds with a proportion > 0 and that proportion, those with a clear-miss destination candidate first
    (the tie-break of ``_any_negative``: destination misses are then never under their share)."""
    sides = config.region_sides()
    kinds = [kind for kind in NEGATIVE_KINDS if config.negative_kinds.get(kind.name, 0) > 0]
    kinds.sort(key=lambda kind: not any(labels[1] == 0 for labels in kind.region_options(sides)))
    total = sum(config.negative_kinds[kind.name] for kind in kinds)
    return [(kind, config.negative_kinds[kind.name] / total) for kind in kinds]


def _any_negative(kinds: list[tuple[SampleKind, float]], counts: Counter, slot: _Slot, draw: _Draw) -> Sample | None:
    """A negative of the kind furthest behind its proportion (``counts``: kind name -> negatives made; the first in
    ``kinds`` on a tie); the other kinds, in the same order, when that one is used up for this slot."""
    order = sorted(range(len(kinds)), key=lambda k: (counts[kinds[k][0].name] + 1) / kinds[k][1])
    for k in order:
        sample = _negative(kinds[k][0], slot, draw)
        if sample is not None:
            return sample
    return None


def _negative(kind: SampleKind, slot: _Slot, draw: _Draw) -> Sample | None:
    """A negative of ``kind`` that uses this slot's instruction, or None when none is left.

    The image pair is the slot's own or, for a kind that swaps the instruction, a partner's (tried in random
    order); the region labels are the kind's options (``draw.sides``: the one-miss options), tried in random order
    when there are several."""
    rng = draw.rng
    if not kind.swaps_instruction:
        images = [slot.frame]
    else:
        candidates = draw.partners.get(slot.frame.types, [])
        images = [candidates[i] for i in rng.permutation(len(candidates))]
    options = kind.region_options(draw.sides)
    for image_pair in images:
        label_options = options if len(options) == 1 else [options[i] for i in rng.permutation(len(options))]
        for wanted in label_options:
            choice = _pick_regions(image_pair, wanted, slot.text, draw)
            if choice is not None:
                y = sample_labels(wanted, image_pair.types, slot.frame.types)
                return _make_sample(image_pair, slot, choice, y, kind, draw)
    return None


def _pick_regions(
    frame: _LabelledPair, wanted: tuple[int, int], text: str, draw: _Draw
) -> tuple[tuple[int, float], tuple[int, float]] | None:
    """A random (target, destination) region pair of the wanted labels not yet used with ``text``."""
    used, rng = draw.used, draw.rng
    targets, destinations = frame.regions["target", wanted[0]], frame.regions["destination", wanted[1]]
    if not targets or not destinations:
        return None
    if draw.nearest_first and 0 in wanted:
        return _nearest_unused(targets, destinations, wanted, text, draw)
    for _ in range(4):  # random tries first: collisions are rare while the pool is large
        t, d = targets[rng.integers(len(targets))], destinations[rng.integers(len(destinations))]
        if (text, t[0], d[0]) not in used:
            return t, d
    combos = [(t, d) for t in targets for d in destinations if (text, t[0], d[0]) not in used]
    return combos[rng.integers(len(combos))] if combos else None


def _nearest_unused(targets: list, destinations: list, wanted: tuple[int, int], text: str, draw: _Draw):
    """The unused (target, destination) whose clear misses are nearest in area (their lists come nearest first;
    the farther of the two decides, then their sum); a positive side is drawn at random."""

    def ranked(regions: list, label: int) -> list:
        if label == 0:
            return list(enumerate(regions))
        return [(0, regions[i]) for i in draw.rng.permutation(len(regions))]

    combos = [
        (max(rank_t, rank_d), rank_t + rank_d, t, d)
        for (rank_t, t), (rank_d, d) in itertools.product(ranked(targets, wanted[0]), ranked(destinations, wanted[1]))
    ]
    combos.sort(key=lambda combo: combo[:2])  # stable: the random order of a positive side stays
    return next(((t, d) for *_, t, d in combos if (text, t[0], d[0]) not in draw.used), None)


def _make_sample(
    image_pair: _LabelledPair,
    slot: _Slot,
    regions: tuple[tuple[int, float], tuple[int, float]],
    y: tuple[int, int],
    kind: SampleKind,
    draw: _Draw,
) -> Sample:
    """The sample of ``image_pair``'s regions and ``slot``'s instruction; its triple is marked used."""
    (target_row, target_iou), (destination_row, destination_iou) = regions
    repeat_idx, text = slot.repeat_idx, slot.text
    draw.used.add((text, target_row, destination_row))
    episode, instruction_episode = image_pair.pair.episode, slot.frame.pair.episode
    return Sample(
        sample_id=sample_id(episode, repeat_idx, instruction_episode, target_row, destination_row, kind.name),
        split=draw.split,
        episode=episode,
        repeat_idx=repeat_idx,
        instruction=text,
        instruction_episode=instruction_episode,
        target_region=target_row,
        destination_region=destination_row,
        target_iou=round(target_iou, 6),
        destination_iou=round(destination_iou, 6),
        y_targ=y[0],
        y_dest=y[1],
        y=int(y[0] and y[1]),
        negative_kind=kind.name,
    )
