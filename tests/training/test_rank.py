"""Ranking one scene: SHeFU's M + N rows against the baseline's M x N, both agreeing with the models' own rows."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from helpers import quick_train_args, write_tiny_dataset

from alfredfc.cli import main
from alfredfc.model.config import ModelConfig
from alfredfc.model.inputs import Regions
from alfredfc.model.models import build_model
from alfredfc.model.tokenizer import TRAIN_SPLIT_VOCAB, load_tokenizer
from alfredfc.rank import Frame, rank_scene
from alfredfc.training.runs import prepare_vocabulary

TINY = dict(max_tokens=12, hidden=32, heads=4, context_regions=3, region_dim=16, dropout=0.0)


@pytest.fixture(scope="module")
def tokenizer(tmp_path_factory):
    vocab = prepare_vocabulary(
        tmp_path_factory.mktemp("vocab"), ["put the mug on the table", "move a book"], TRAIN_SPLIT_VOCAB, 200
    )
    return load_tokenizer(vocab, 12)


def frame(rng, count):
    return Frame(rng.normal(size=(count, 16)).astype(np.float32), rng.random((count, 7)).astype(np.float32))


def one(frame_: Frame, row: int) -> Regions:
    return Regions(
        torch.from_numpy(frame_.features[row : row + 1])[None],
        torch.from_numpy(frame_.geometry[row : row + 1])[None],
        torch.ones(1, 1, dtype=torch.bool),
    )


def context(frame_: Frame, k: int) -> Regions:
    return Regions(
        torch.from_numpy(frame_.features[:k])[None],
        torch.from_numpy(frame_.geometry[:k])[None],
        torch.ones(1, k, dtype=torch.bool),
    )


@pytest.mark.parametrize("kind", ["shefu", "tdu"])
def test_rank_scores_every_candidate_like_single_rows(kind, tokenizer):
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    model = build_model(ModelConfig(kind=kind, vocab_size=tokenizer.get_vocab_size(), **TINY)).eval()
    targets, destinations = frame(rng, 5), frame(rng, 4)
    ranking = rank_scene(model, tokenizer, "put the mug on the table", targets, destinations, chunk_rows=7)
    assert ranking.rows_scored == (5 + 4 if kind == "shefu" else 5 * 4)
    from alfredfc.model.tokenizer import encode

    text = encode(tokenizer, ["put the mug on the table"])
    with torch.no_grad():
        if kind == "shefu":
            p = model(text, torch.tensor([1]), one(destinations, 2), context(destinations, 3)).softmax(-1)[0, 1]
            assert ranking.destination_probabilities[2] == pytest.approx(float(p), abs=1e-5)
            assert ranking.best_target == int(ranking.target_probabilities.argmax())
        else:
            both = Regions(
                *(
                    torch.cat(pair, 1)
                    for pair in zip(
                        (context(targets, 3).features, context(targets, 3).geometry, context(targets, 3).mask),
                        (
                            context(destinations, 3).features,
                            context(destinations, 3).geometry,
                            context(destinations, 3).mask,
                        ),
                    )
                )
            )
            p = model(text, one(targets, 1), one(destinations, 3), both).softmax(-1)[0, 1]
            assert ranking.target_probabilities[1] >= float(p) - 1e-5
    assert 0.0 <= ranking.best_probability <= 1.0
    assert ranking.pair_probabilities.shape == (5, 4)
    assert ranking.best_probability == pytest.approx(float(ranking.pair_probabilities.max()), abs=1e-6)
    if kind == "shefu":  # the O(M + N) path: the pair scores are the outer product of the two modes'
        np.testing.assert_allclose(
            ranking.pair_probabilities, np.outer(ranking.target_probabilities, ranking.destination_probabilities)
        )


@pytest.mark.parametrize("kind", ["shefu", "tdu"])
def test_rank_split_ranks_every_instruction_of_every_image_pair(kind, tmp_path):
    """The ranking evaluation: each test pair's instructions, its one true pair found by IoU, ranked by brute force."""
    from alfredfc.dataset.io import read_jsonl
    from alfredfc.metrics import true_pair_rank
    from alfredfc.rank import rank_split, scene_from_dataset

    data = write_tiny_dataset(tmp_path / "data", seed=3, pairs=(8, 4, 4))
    texts = [i["text"] for p in read_jsonl(data / "pairs.jsonl") for i in p["instructions"]]
    tokenizer = load_tokenizer(prepare_vocabulary(tmp_path / "vocab", texts, TRAIN_SPLIT_VOCAB, 200), 12)
    torch.manual_seed(0)
    model = build_model(ModelConfig(kind=kind, vocab_size=tokenizer.get_vocab_size(), **{**TINY, "region_dim": 1024}))
    result = rank_split(model, tokenizer, data, "test")
    assert result["scenes"] == 4 * 2 and result["scenes_without_true_pair"] == 0 and result["seconds_per_scene"] > 0
    iou = np.load(data / "regions" / "iou.npy")
    test_episodes = {s["episode"] for s in read_jsonl(data / "samples" / "test.jsonl")}
    ranks = []
    for pair in read_jsonl(data / "pairs.jsonl"):
        if pair["episode"] in test_episodes:
            _, targets, destinations = scene_from_dataset(data, pair["pair_index"])
            hits = [iou[slice(*pair[key])] >= 0.7 for key in ("target_regions", "destination_regions")]
            for instruction in pair["instructions"]:
                ranking = rank_scene(model, tokenizer, instruction["text"], targets, destinations)
                ranks.append(true_pair_rank(ranking.pair_probabilities, np.outer(*hits)))
    assert result["mrr"] == pytest.approx(float(np.mean([r.reciprocal() for r in ranks])))
    assert result["recall@5"] == pytest.approx(float(np.mean([r.recall_at(5) for r in ranks])))


@pytest.mark.slow
def test_rank_command_on_a_trained_run(tmp_path, capsys):
    data = write_tiny_dataset(tmp_path / "data", seed=3, pairs=(8, 4, 4))
    assert main(quick_train_args(data, tmp_path / "run", context_regions=3)) == 0
    capsys.readouterr()
    assert main(["rank", str(tmp_path / "run"), "--data", str(data), "--pair-index", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    pair = json.loads((data / "pairs.jsonl").read_text().splitlines()[1])
    assert result["rows_scored"] == 12 and len(result["target_probabilities"]) == 6
    assert pair["target_regions"][0] <= result["best_target_region"] < pair["target_regions"][1]
    assert result["instruction"] == pair["instructions"][0]["text"]
