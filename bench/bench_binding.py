"""Whether a build's samples carry the word-to-type match that the instruction negatives test (issue 35), with no
neural network: a co-occurrence probe that knows each true region's ALFRED type (what type-embedding features
name). From the train split's positives it counts how often each instruction word comes with each object type
(target side) and receptacle type (destination side); a sample scores the best pointwise mutual information of any of
its words with its target's type, and the same with its destination's, and the lower of the two is compared with a
threshold fitted on the train split. Only the samples whose candidates are both true regions are scored (positives
and instruction negatives: there only the words tell them apart). If the probe separates them and a model on
type-embedding features does not, the data is not what is missing. Prints one line per split and kind."""

import argparse
import math
import re
from collections import Counter
from pathlib import Path

import numpy as np

from alfredfc.dataset.format import PAIRS
from alfredfc.dataset.io import read_jsonl

SCORED_KINDS = ("none", "instruction")  # both candidates are true regions of the image pair
SIDES = (("target", "object_type"), ("destination", "receptacle_type"))


def words(text: str) -> set[str]:
    return set(re.findall(r"[a-z]+", text.lower()))


class CooccurrenceProbe:
    """Word-type counts of the positives it is fitted on; ``score`` is the lower side's best PMI (add-0.1)."""

    def __init__(self, positives: list[dict], types: dict[str, dict]):
        self.types = types
        self.pairs = {side: Counter() for side, _ in SIDES}
        self.type_counts = {side: Counter() for side, _ in SIDES}
        self.word_counts: Counter = Counter()
        for sample in positives:
            text = words(sample["instruction"])
            self.word_counts.update(text)
            for side, key in SIDES:
                type_name = types[sample["episode"]][key]
                self.type_counts[side][type_name] += 1
                self.pairs[side].update((word, type_name) for word in text)
        self.size = len(positives)

    def _best_pmi(self, side: str, type_name: str, text: set[str]) -> float:
        def pmi(word: str) -> float:
            together = self.pairs[side][word, type_name] + 0.1
            return math.log(
                together * self.size / ((self.type_counts[side][type_name] + 1) * (self.word_counts[word] + 1))
            )

        return max((pmi(word) for word in text), default=-math.inf)

    def score(self, sample: dict) -> float:
        text, pair = words(sample["instruction"]), self.types[sample["episode"]]
        return min(self._best_pmi(side, pair[key], text) for side, key in SIDES)


def fitted_threshold(scores: np.ndarray, labels: np.ndarray) -> float:
    """The score threshold of highest accuracy on (scores, labels): y = 1 where score >= threshold."""
    candidates = np.unique(scores)
    accuracy = [np.mean((scores >= t) == labels) for t in candidates]
    return float(candidates[int(np.argmax(accuracy))])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("data", type=Path, help="a build (alfredfc build / demo output)")
    args = parser.parse_args()
    types = {pair["episode"]: pair for pair in read_jsonl(args.data / PAIRS)}
    splits = {s: list(read_jsonl(args.data / "samples" / f"{s}.jsonl")) for s in ("train", "val", "test")}
    probe = CooccurrenceProbe([s for s in splits["train"] if s["negative_kind"] == "none"], types)
    scored = [s for s in splits["train"] if s["negative_kind"] in SCORED_KINDS]
    threshold = fitted_threshold(np.array([probe.score(s) for s in scored]), np.array([s["y"] for s in scored]))
    accuracy = {}
    for split, samples in splits.items():
        for kind in SCORED_KINDS:
            rows = [s for s in samples if s["negative_kind"] == kind]
            correct = [(probe.score(s) >= threshold) == bool(s["y"]) for s in rows]
            accuracy[split, kind] = f"{100 * np.mean(correct):.1f}%" if rows else "-"
            print(f"{split} {kind}: {len(rows)} samples, co-occurrence probe accuracy {accuracy[split, kind]}")
    print(
        f"summary: the probe gets {accuracy['test', 'instruction']} of the test instruction negatives and "
        f"{accuracy['test', 'none']} of the test positives"
    )


if __name__ == "__main__":
    main()
