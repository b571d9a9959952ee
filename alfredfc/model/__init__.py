"""SHeFU and the extended-TDU baseline as torch modules; training and inference on a dataset are ``alfredfc.training``."""

from alfredfc.model.config import ModelConfig
from alfredfc.model.kinds import MODEL_KINDS, ModelKind
from alfredfc.model.inputs import Regions, SampleBatch, Text
from alfredfc.model.models import ExtendedTDU, SHeFU, build_model, count_parameters
from alfredfc.model.objective import Outputs, compute_outputs

__all__ = [
    "MODEL_KINDS", "ModelKind", "ModelConfig", "Regions", "SampleBatch", "Text", "ExtendedTDU", "SHeFU", "build_model",
    "count_parameters", "Outputs", "compute_outputs",
]
