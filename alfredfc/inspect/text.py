"""Word counts of instructions, the way the paper's dataset table reports them.

One tokenisation is used everywhere (``words``): lowercase, then a word is a maximal run of letters or digits,
with apostrophes inside a word kept ("don't", "tv's"). Punctuation is not a word and case does not make a new one.
``whitespace`` (lowercase, split on spaces, punctuation left attached) is kept only to compare with the paper,
whose tokenisation is not stated; it counts "table" and "table." as two vocabulary entries.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass

_WORD = re.compile(r"[^\W_]+(?:'[^\W_]+)*")


def words(text: str) -> list[str]:
    return _WORD.findall(text.lower())


def whitespace_words(text: str) -> list[str]:
    return text.lower().split()


TOKENISATIONS: dict[str, Callable[[str], list[str]]] = {"words": words, "whitespace": whitespace_words}


@dataclass(frozen=True)
class TextStats:
    """The paper's dataset table: image pairs, instructions, vocabulary size, total and mean words."""

    image_pairs: int
    instructions: int
    vocabulary: int
    total_words: int
    mean_words: float
    tokenisation: str


def text_stats(instructions_per_pair: Iterable[Iterable[str]], tokenisation: str = "words") -> TextStats:
    """Counts over every instruction of every image pair (one pair = one iterable of its instructions)."""
    tokenise = TOKENISATIONS[tokenisation]
    pairs = instructions = total = 0
    vocabulary: set[str] = set()
    for pair_instructions in instructions_per_pair:
        pairs += 1
        for text in pair_instructions:
            tokens = tokenise(text)
            instructions += 1
            total += len(tokens)
            vocabulary.update(tokens)
    mean = total / instructions if instructions else 0.0
    return TextStats(pairs, instructions, len(vocabulary), total, mean, tokenisation)
