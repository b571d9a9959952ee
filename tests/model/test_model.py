"""SHeFU, its ablations and the baseline on tiny configurations (plus the paper-size parameter count)."""

from __future__ import annotations

import io

import pytest
import torch
import torch.nn.functional as F

from alfredfc.model.config import ModelConfig
from alfredfc.model.inputs import Regions, SampleBatch, Text
from alfredfc.model.layers import max_pool_pairs, max_pool_width
from alfredfc.model.models import build_model, count_parameters, switching_head
from alfredfc.model.objective import compute_outputs

TINY = dict(vocab_size=50, max_tokens=12, hidden=32, heads=4, context_regions=5, region_dim=16)


def regions(batch, n, dim=16, valid=None):
    mask = torch.ones(batch, n, dtype=torch.bool) if valid is None else torch.arange(n)[None] < valid[:, None]
    return Regions(torch.randn(batch, n, dim), torch.rand(batch, n, 7), mask)


def sample_batch(batch=3, tokens=7) -> SampleBatch:
    lengths = torch.tensor([tokens, 4, 5][:batch])
    mask = torch.arange(tokens)[None] < lengths[:, None]
    ids = torch.randint(5, 50, (batch, tokens)).masked_fill(~mask, 0)
    labels = torch.tensor([1, 0, 1][:batch])
    return SampleBatch(
        Text(ids, mask),
        regions(batch, 1),
        regions(batch, 1),
        regions(batch, 5, valid=torch.tensor([5, 3, 1])),
        regions(batch, 5),
        labels,
        torch.tensor([1, 1, 0][:batch]),
        labels * torch.tensor([1, 1, 0][:batch]),
    )


@pytest.mark.parametrize("kind", ["shefu", "tdu", "shefu-no-head", "shefu-no-tail"])
def test_forward_backward_every_kind(kind):
    torch.manual_seed(0)
    model = build_model(ModelConfig(kind=kind, **TINY))
    outputs = compute_outputs(model, sample_batch())
    assert outputs.y_hat.shape == (3,) and outputs.loss.ndim == 0 and torch.isfinite(outputs.loss)
    outputs.loss.backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert all(g is not None for g in grads[:3]) and sum(float(g.abs().sum()) for g in grads if g is not None) > 0


def test_switching_head_zero_fills_the_inactive_slot():
    candidate = regions(2, 1)
    mode = torch.tensor([0, 1])
    target_slot, destination_slot = switching_head(mode, candidate, fill_inactive=True)
    assert torch.equal(target_slot.features[0], candidate.features[0]) and not destination_slot.features[0].any()
    assert torch.equal(destination_slot.features[1], candidate.features[1]) and not target_slot.geometry[1].any()
    same_t, same_d = switching_head(mode, candidate, fill_inactive=False)
    assert torch.equal(same_t.features, candidate.features) and torch.equal(same_d.features, candidate.features)


def test_switching_tail_uses_the_head_of_the_row_mode():
    torch.manual_seed(0)
    model = build_model(ModelConfig(**TINY)).eval()
    batch = sample_batch()
    with torch.no_grad():
        model.heads[1].bias[1] += 200.0  # the destination head now says "match" with huge margin
        logits = model(batch.text, torch.tensor([0, 1, 1]), batch.target, batch.target_context)
    assert logits[1, 1] - logits[1, 0] > 150 and logits[2, 1] - logits[2, 0] > 150
    assert abs(float(logits[0, 1] - logits[0, 0])) < 50


def test_max_pool_pairs_ignores_padding_and_halves_length():
    x = torch.tensor([[[1.0], [5.0], [-3.0], [9.0], [2.0]]])
    mask = torch.tensor([[True, True, True, False, True]])
    pooled, pooled_mask = max_pool_pairs(x, mask)
    assert pooled.squeeze().tolist() == [5.0, -3.0, 2.0] and pooled_mask.tolist() == [[True, True, True]]
    pooled, pooled_mask = max_pool_pairs(x, torch.tensor([[True, True, False, False, False]]))
    assert pooled.squeeze().tolist() == [5.0, 0.0, 0.0] and pooled_mask.tolist() == [[True, False, False]]
    assert max_pool_width(torch.arange(8.0).view(1, 1, 8)).tolist() == [[[1.0, 3.0, 5.0, 7.0]]]


def hidden_shapes(model) -> list:
    """(input shape, valid positions) of every encoder layer in one forward pass of ``sample_batch()``."""
    seen = []
    for layer in model.body.encoder.layers:
        layer.register_forward_hook(
            lambda m, a, k, out: seen.append((tuple(a[0].shape), int((~k["src_key_padding_mask"]).sum()))),
            with_kwargs=True,
        )
    batch = sample_batch()
    model(batch.text, torch.tensor([0, 1, 0]), batch.target, batch.target_context)
    return seen


def test_default_funnel_halves_h_exactly_by_the_width():
    """The paper's H^(l) = floor(H^(l-1) / 2) and A^(l) = floor(A^(l-1) / 2): same positions, half the width."""
    config = ModelConfig(**{**TINY, "layers": 3, "heads": 8})
    shapes = [shape for shape, _ in hidden_shapes(build_model(config))]
    assert shapes == [(3, 14, 32), (3, 14, 16), (3, 14, 8)]
    assert [config.layer_heads(layer) for layer in range(3)] == [8, 4, 2]
    sizes = [n * width for _, n, width in shapes]
    assert all(after == before // 2 for before, after in zip(sizes, sizes[1:]))
    sequence = ModelConfig(**{**TINY, "heads": 8, "pool_sequence": True, "pool_width": False})
    assert [shape for shape, _ in hidden_shapes(build_model(sequence))] == [(3, 14, 32), (3, 9, 32)]
    assert sequence.layer_heads(1) == 4  # heads halve whichever axis the funnel pools


def test_h4_funnel_option_pools_sequence_and_width_keeping_cls_and_slots():
    config = ModelConfig(**{**TINY, "layers": 3, "heads": 8, "pool_sequence": True})
    seen = hidden_shapes(build_model(config))
    # tokens 7 + 2 slots + 5 regions = 14 -> [CLS] + ceil(6/2) + 2 + ceil(5/2) = 9 -> 1 + 2 + 2 + 2 = 7
    assert [shape for shape, _ in seen] == [(3, 14, 32), (3, 9, 16), (3, 7, 8)]
    # valid positions: row lengths 7/4/5 tokens, 5/3/1 regions -> pooled masks follow the padding
    assert seen[0][1] == (7 + 4 + 5) + 3 * 2 + (5 + 3 + 1)
    assert seen[1][1] == (1 + 3 + 1 + 2 + 1 + 2) + 3 * 2 + (3 + 2 + 1)
    assert config.layer_heads(1) == 4 and ModelConfig(**{**TINY, "kind": "tdu"}).layer_width(1) == 32


def test_loss_is_the_weighted_sum_of_the_two_modes():
    torch.manual_seed(0)
    model = build_model(ModelConfig(**{**TINY, "dropout": 0.0})).eval()
    batch = sample_batch()
    both = compute_outputs(model, batch)
    only_target = compute_outputs(model, batch, lambda_targ=1.0, lambda_dest=0.0)
    only_destination = compute_outputs(model, batch, lambda_targ=0.0, lambda_dest=2.0)
    assert torch.allclose(both.loss, only_target.loss + only_destination.loss / 2)
    logits = model(batch.text, torch.zeros(3, dtype=torch.long), batch.target, batch.target_context)
    assert torch.allclose(only_target.loss, F.cross_entropy(logits, batch.y_targ), atol=1e-6)


def test_checkpoint_round_trip_with_weights_only():
    torch.manual_seed(0)
    config = ModelConfig(**TINY)
    model = build_model(config).eval()
    buffer = io.BytesIO()
    torch.save(model.state_dict(), buffer)
    buffer.seek(0)
    restored = build_model(ModelConfig.from_dict(config.to_dict())).eval()
    restored.load_state_dict(torch.load(buffer, weights_only=True))
    batch = sample_batch()
    assert torch.equal(compute_outputs(model, batch).p, compute_outputs(restored, batch).p)


def test_paper_setting_has_about_33m_parameters():
    counts = {kind: count_parameters(build_model(ModelConfig(kind=kind))) for kind in ("shefu", "tdu")}
    print(f"trainable parameters at the paper's setting: {counts}")
    # 30522 x 768 WordPiece embeddings (23.4M) + layer 1 at 768 (7.1M) + layer 2 at 384 (1.8M) + 3 region FCs (2.4M)
    assert 33_000_000 < counts["shefu"] < 36_000_000
    # a second layer kept at 768 (a sequence-only funnel) would be far from the paper's "approximately 33 M"
    assert count_parameters(build_model(ModelConfig(pool_sequence=True, pool_width=False))) > 39_000_000
