"""The default tokeniser is BERT's: the bert-base-uncased WordPiece vocabulary shipped in the package."""

from __future__ import annotations

import pytest
from helpers import SHARED, needs_shared

from alfredfc.model.tokenizer import (
    BERT_VOCAB,
    BERT_VOCAB_PATH,
    BERT_VOCAB_SHA256,
    TRAIN_SPLIT_VOCAB,
    encode,
    load_tokenizer,
    sha256_of,
)
from alfredfc.paths import DEFAULT_TRAIN_RECIPE
from alfredfc.recipe import load_recipe
from alfredfc.training.recipe import TrainRecipe
from alfredfc.training.runs import prepare_vocabulary

SHARED_VOCAB = SHARED / "vocab" / "bert-base-uncased-vocab.txt"


def test_shipped_vocabulary_is_bert_base_uncased_with_its_notice():
    lines = BERT_VOCAB_PATH.read_text(encoding="utf-8").splitlines()
    assert len(lines) == 30522 and sha256_of(BERT_VOCAB_PATH) == BERT_VOCAB_SHA256
    assert [lines[i] for i in (0, 100, 101, 102, 103)] == ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"]
    assert "Apache License, Version 2.0" in (BERT_VOCAB_PATH.parent / "LICENSE-BERT-VOCAB.txt").read_text()
    assert load_recipe(DEFAULT_TRAIN_RECIPE, TrainRecipe).tokenizer.vocab == BERT_VOCAB


@needs_shared("vocab/bert-base-uncased-vocab.txt")
def test_shipped_vocabulary_is_the_copy_in_shared():
    assert BERT_VOCAB_PATH.read_bytes() == SHARED_VOCAB.read_bytes()  # the file it was taken from


def test_bert_wordpiece_splits_unseen_words_into_pieces(tmp_path):
    vocab = prepare_vocabulary(tmp_path, [], BERT_VOCAB, 30522)
    assert vocab.read_bytes() == BERT_VOCAB_PATH.read_bytes()
    tokenizer = load_tokenizer(vocab, 16)
    encoding = tokenizer.encode("Put the Salt shaker into a kitchen drawer.")
    assert encoding.tokens[0] == "[CLS]" and encoding.tokens[-1] == "[SEP]" and "salt" in encoding.tokens
    assert encode(tokenizer, ["put the mug away", "a"]).ids.shape == (2, 6)  # padded to the longest
    assert "##" in "".join(tokenizer.encode("countertops").tokens)  # WordPiece continuation pieces


def test_train_split_vocabulary_and_bad_choices(tmp_path):
    vocab = prepare_vocabulary(tmp_path / "a", ["put the mug on the table", "move a book"], TRAIN_SPLIT_VOCAB, 200)
    assert len(vocab.read_text().splitlines()) < 100
    with pytest.raises(ValueError, match="tokenizer.vocab is empty"):
        prepare_vocabulary(tmp_path / "b", [], "", 200)
    with pytest.raises(FileNotFoundError, match="missing.txt"):
        prepare_vocabulary(tmp_path / "c", [], str(tmp_path / "missing.txt"), 200)
