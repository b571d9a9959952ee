"""The model's configuration: one frozen dataclass, stored as JSON beside every checkpoint.

The funnel, and why by default it halves the width and keeps the sequence.

The paper (Sec. IV-C, V-B): layer 1 takes H^(1) = (K + D_l + 1) x 768, i.e. H counts every position times the
width; "the dimension of the query, key, and value in the l (>1)-th layer is computed as H^(l) = floor(H^(l-1)/2)",
"the number of attention heads ... A^(l) = floor(A^(l-1)/2)", by max-pooling applied to query, key and value.
Halving H once means pooling ONE axis; pooling both (sequence pairs and width) gives H/4.
Which axis the text does not name; three facts decide for the width:
- "dimension of the query, key, and value" is the size of those vectors, which is the width;
- heads halve with it: at half width and half heads every head keeps BERT's 64 channels (384 / 6), whereas a
  sequence-pooled layer at full width would have to double each head to 128 channels for no stated reason;
- "approximately 33 M trainable parameters": at K = 16, D_l = 40 and the 30,522-token BERT vocabulary, a second
  layer 384 wide gives 34.7M; a second layer kept at 768 (sequence pooling only) gives 40.0M.
So layer 2 is 384 wide with 6 heads over the same K + D_l + 2 positions (our sequence has both candidate slots,
one of them zero-filled by the Switching Head, where the paper's count has one). Funnel-Transformer's own pooling
(the paper cites it) is along the sequence; pool_sequence = true gives that, alone or with the width.

The context regions, and why by default they are the active candidate's own frame (``context = "active"``).

Line 108 says the Switching Head-Tail mechanisms "use visual and linguistic information about the destination
when predicting the target object, and vice-versa". Read as an input, that would ask for destination-frame regions
in target mode (``context = "both"``); three facts of the same paper read it as the shared model instead:
- the sentences before it say how: the Switching Head "conditions the model by implicitly sharing the parameters
  required to predict the target object and the destination", the Switching Tail "enables multi-task learning";
  one model trained on both modes carries what it learns of destinations into the target mode through its weights;
- the Switching Head's own equation zero-fills x_dest in target mode (and x_targ in destination mode): the paper
  takes the other candidate's pixels out of the input on purpose, which a destination-frame context would put back;
- the sequence has "K + D_l + 1" positions with K "the maximum number of detected regions in an image": K regions
  of one image, where "both" gives 2K.
So "active" is the default and "both" (K regions of each frame in both modes, O(M + N) all the same) the option;
both were measured on the demo (docs/results.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from alfredfc.model.kinds import MODEL_KINDS, ModelKind
from alfredfc.recipe import ranged

CONTEXT_POLICIES = ("active", "both")
# the blind controls (ours): what of each region the model is kept from seeing: "features", the fc6 vector (no
# vision; geometry and language left); "geometry", the 7-d box geometry alone; "features+geometry", both
# (language alone)
BLIND_INPUTS = ("none", "features", "geometry", "features+geometry")


@dataclass(frozen=True)
class ModelConfig:
    """Sizes and the choices the paper leaves open (each one documented where it is used).

    ``kind``: a name of ``MODEL_KINDS`` (alfredfc.model.kinds): ``shefu`` (Switching Head and Tail),
    ``shefu-no-head`` (both candidate slots hold the active candidate), ``shefu-no-tail`` (one shared head for both
    modes), ``tdu`` (extended TDU baseline: both candidates at once, predicts y directly, plain UNITER encoder
    without funnel pooling).
    """

    kind: str = "shefu"
    vocab_size: int = ranged(30522, "vocabulary")
    max_tokens: int = ranged(40, "tokens")  # D_l: instruction tokens incl. [CLS] and [SEP]; longer ones are truncated
    hidden: int = ranged(768, "width")  # width of the first layer
    layers: int = ranged(2, "layers")  # L
    heads: int = ranged(12, "heads")  # A^(1)
    ffn_ratio: int = ranged(4, "ffn_ratio")
    dropout: float = ranged(0.1, "fraction")
    region_dim: int = 1024  # fc6 feature size
    geometry_dim: int = 7
    context_regions: int = ranged(16, "context_regions")  # K: detected regions per frame given as context
    # "active": the context is the active candidate's own frame (target frame in target mode, destination frame in
    # destination mode); "both": K regions of each frame in both modes. The tdu baseline always sees both frames.
    context: str = "active"
    # The funnel (see the module docstring): by default layer l > 1 is half as wide with half the heads and the same
    # sequence, so H^(l) = floor(H^(l-1) / 2) exactly. pool_sequence = true with pool_width = true is the earlier
    # H/4 funnel; pool_sequence = true with pool_width = false halves H along the sequence instead.
    pool_sequence: bool = False  # halve the sequence between layers by max-pooling neighbour pairs
    pool_width: bool = True  # halve the width between layers by max-pooling neighbour channels
    keep_unpooled: bool = True  # [CLS] and the two candidate slots are never pooled
    blind: str = "none"  # one of BLIND_INPUTS: region inputs zeroed in every forward pass (train, eval, ranking)

    def __post_init__(self):
        if self.kind not in MODEL_KINDS:
            raise ValueError(f"model kind {self.kind!r} is not one of {', '.join(MODEL_KINDS)}")
        if self.context not in CONTEXT_POLICIES:
            raise ValueError(f"context {self.context!r} is not one of {', '.join(CONTEXT_POLICIES)}")
        if self.blind not in BLIND_INPUTS:
            raise ValueError(f"blind {self.blind!r} is not one of {', '.join(BLIND_INPUTS)}")
        for layer in range(self.layers):
            width, heads = self.layer_width(layer), self.layer_heads(layer)
            if heads < 1 or width % heads:
                raise ValueError(f"layer {layer + 1}: width {width} is not divisible by {heads} heads")

    @property
    def model_kind(self) -> ModelKind:
        return MODEL_KINDS[self.kind]

    @property
    def funnel(self) -> bool:
        return self.model_kind.funnel and (self.pool_sequence or self.pool_width)

    def layer_width(self, layer: int) -> int:
        """The width of layer ``layer`` (0-based): halved per layer when the funnel pools widths."""
        return self.hidden >> layer if self.funnel and self.pool_width else self.hidden

    def layer_heads(self, layer: int) -> int:
        """A^(l) = floor(A^(l-1) / 2) in every funnel, whichever axis it pools (the paper's rule for the heads)."""
        return self.heads >> layer if self.funnel else self.heads

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> ModelConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown model config keys: {', '.join(unknown)}")
        return cls(**data)

    def with_(self, **changes) -> ModelConfig:
        return replace(self, **changes)
