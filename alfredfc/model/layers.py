"""Building blocks: embedders for words and regions, the funnel pooling and the encoder stack."""

from __future__ import annotations

import torch
from torch import nn

from alfredfc.model.config import ModelConfig
from alfredfc.model.inputs import Regions, Text


class TextEmbedder(nn.Module):
    """WordPiece ids -> word + position embeddings, LayerNorm, dropout (BERT without token types)."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.words = nn.Embedding(config.vocab_size, config.hidden, padding_idx=0)
        self.positions = nn.Embedding(config.max_tokens, config.hidden)
        self.norm = nn.LayerNorm(config.hidden)
        self.dropout = nn.Dropout(config.dropout)

    def forward(self, text: Text) -> torch.Tensor:
        positions = torch.arange(text.ids.shape[1], device=text.ids.device)
        return self.dropout(self.norm(self.words(text.ids) + self.positions(positions)))


class RegionEmbedder(nn.Module):
    """UNITER's region embedding: LayerNorm(FC(fc6)) + LayerNorm(FC(7-d geometry)), then dropout; a blind
    control (``config.blind``) sees zeros in place of what it is blind to."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.blind = config.blind
        self.feature = nn.Sequential(nn.Linear(config.region_dim, config.hidden), nn.LayerNorm(config.hidden))
        self.geometry = nn.Sequential(nn.Linear(config.geometry_dim, config.hidden), nn.LayerNorm(config.hidden))
        self.dropout = nn.Dropout(config.dropout)

    def forward(self, regions: Regions) -> torch.Tensor:
        features, geometry = regions.features, regions.geometry
        if "features" in self.blind:
            features = torch.zeros_like(features)
        if "geometry" in self.blind:
            geometry = torch.zeros_like(geometry)
        return self.dropout(self.feature(features) + self.geometry(geometry))


def max_pool_pairs(x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Max-pool neighbouring positions (kernel 2, stride 2) ignoring padding; a pooled slot is valid if either was.

    An odd length gets one padding position at the end, so the length becomes ceil(n / 2).
    """
    batch, length, width = x.shape
    if length % 2:
        x = torch.cat([x, x.new_zeros(batch, 1, width)], 1)
        mask = torch.cat([mask, mask.new_zeros(batch, 1)], 1)
    masked = x.masked_fill(~mask[..., None], float("-inf"))
    pooled = masked.view(batch, -1, 2, width).amax(2)
    pooled_mask = mask.view(batch, -1, 2).any(2)
    return pooled.masked_fill(~pooled_mask[..., None], 0.0), pooled_mask


def max_pool_width(x: torch.Tensor) -> torch.Tensor:
    """Halve the width by max-pooling neighbouring channels (no parameters, as in the paper's H^(l) rule)."""
    return x.view(*x.shape[:-1], x.shape[-1] // 2, 2).amax(-1)


class FunnelEncoder(nn.Module):
    """L transformer layers; between layers the funnel max-pools the hidden states that become the next layer's
    query, key and value (the paper pools all three, unlike Funnel-Transformer which pools only the query).

    ``segments`` lists ``(length, poolable)`` parts of the sequence; each poolable part is pooled on its own so that
    words are never merged with regions. With ``keep_unpooled`` the caller marks [CLS] and the candidate slots as
    not poolable.
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.layers = nn.ModuleList(
            nn.TransformerEncoderLayer(
                d_model=config.layer_width(layer),
                nhead=config.layer_heads(layer),
                dim_feedforward=config.ffn_ratio * config.layer_width(layer),
                dropout=config.dropout,
                activation="gelu",
                batch_first=True,
            )
            for layer in range(config.layers)
        )

    def pool(self, x, mask, segments):
        if self.config.pool_sequence:
            parts, masks, new_segments, start = [], [], [], 0
            for length, poolable in segments:
                part, part_mask = x[:, start : start + length], mask[:, start : start + length]
                if poolable:
                    part, part_mask = max_pool_pairs(part, part_mask)
                parts.append(part)
                masks.append(part_mask)
                new_segments.append((part.shape[1], poolable))
                start += length
            x, mask, segments = torch.cat(parts, 1), torch.cat(masks, 1), new_segments
        if self.config.pool_width:
            x = max_pool_width(x)
        return x, mask, segments

    def forward(self, x: torch.Tensor, mask: torch.Tensor, segments: list[tuple[int, bool]]) -> torch.Tensor:
        """Hidden states [B, n, H] and validity mask [B, n] -> the final layer's first position ([CLS])."""
        for index, layer in enumerate(self.layers):
            if index and self.config.funnel:
                x, mask, segments = self.pool(x, mask, segments)
            x = layer(x, src_key_padding_mask=~mask)
        return x[:, 0]
