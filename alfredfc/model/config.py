"""The model's configuration: one frozen dataclass, stored as JSON beside every checkpoint."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

MODEL_KINDS = ("shefu", "tdu", "shefu-no-head", "shefu-no-tail")
CONTEXT_POLICIES = ("active", "both")


@dataclass(frozen=True)
class ModelConfig:
    """Sizes and the choices the paper leaves open (each one documented where it is used).

    ``kind``: ``shefu`` (Switching Head and Tail), ``shefu-no-head`` (both candidate slots hold the active
    candidate), ``shefu-no-tail`` (one shared head for both modes), ``tdu`` (extended TDU baseline: both candidates
    at once, predicts y directly, plain UNITER encoder without funnel pooling).
    """

    kind: str = "shefu"
    vocab_size: int = 30522
    max_tokens: int = 40  # D_l: instruction tokens incl. [CLS] and [SEP]; longer ones are truncated
    hidden: int = 768  # width of the first layer
    layers: int = 2  # L
    heads: int = 12  # A^(1)
    ffn_ratio: int = 4
    dropout: float = 0.1
    region_dim: int = 1024  # fc6 feature size
    geometry_dim: int = 7
    context_regions: int = 16  # K: detected regions per frame given as context
    # "active": the context is the active candidate's own frame (target frame in target mode, destination frame in
    # destination mode); "both": K regions of each frame in both modes. The tdu baseline always sees both frames.
    context: str = "active"
    pool_sequence: bool = True  # funnel: halve the sequence between layers by max-pooling neighbour pairs
    pool_width: bool = True  # funnel: halve the width between layers (heads halve with it)
    keep_unpooled: bool = True  # [CLS] and the two candidate slots are never pooled

    def __post_init__(self):
        if self.kind not in MODEL_KINDS:
            raise ValueError(f"model kind {self.kind!r} is not one of {', '.join(MODEL_KINDS)}")
        if self.context not in CONTEXT_POLICIES:
            raise ValueError(f"context {self.context!r} is not one of {', '.join(CONTEXT_POLICIES)}")
        for layer in range(self.layers):
            width, heads = self.layer_width(layer), self.layer_heads(layer)
            if heads < 1 or width % heads:
                raise ValueError(f"layer {layer + 1}: width {width} is not divisible by {heads} heads")

    @property
    def funnel(self) -> bool:
        return self.kind != "tdu" and (self.pool_sequence or self.pool_width)

    def layer_width(self, layer: int) -> int:
        """H^(l) = floor(H^(l-1) / 2) in the width when the funnel pools widths."""
        return self.hidden >> layer if self.funnel and self.pool_width else self.hidden

    def layer_heads(self, layer: int) -> int:
        return self.heads >> layer if self.funnel and self.pool_width else self.heads

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ModelConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown model config keys: {', '.join(unknown)}")
        return cls(**data)

    def with_(self, **changes) -> "ModelConfig":
        return replace(self, **changes)
