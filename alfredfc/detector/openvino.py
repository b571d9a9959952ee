"""The ``openvino-*`` detector backends: the detector's trunk compiled by OpenVINO, the rest of the stage in torch.

OpenVINO runs the ``DetectorTrunk`` (the folded backbone + FPN and the RPN head's convolutions, nearly all of the
arithmetic) and hands its outputs back as float32 tensors; anchors, proposals, NMS, RoI pooling and the box head
stay torchvision's, so the outputs (boxes, scores, classes, ReLU(fc6)) take the same code path as the torch
backend's.

``openvino-bf16`` runs the trunk in bfloat16 (AMX or AVX512-BF16; on CPUs without them OpenVINO emulates it, slower
than float32); ``openvino-int8`` quantises it to int8 (NNCF post-training quantisation: per-channel weights,
activation ranges from calibration frames, fast bias correction) and runs it on the CPU's int8 instructions (VNNI,
AMX), its float layers in OpenVINO's choice for the CPU (bfloat16 where it has bfloat16 instructions, float32
elsewhere; ``float_precision()`` says which); ``openvino-f32`` runs it in float32. The calibration frames come from
the root being built (``CalibrationFrames``), never from a shipped file, and the quantised model is cached under
the hash of the trunk's weights, the calibration frames' bytes and the versions that made it, so a resumed build
reuses it and a rebuild gets the same model back. One compiled model per input shape (ALFRED's 300 px frames all
resize to one).
"""

from __future__ import annotations

import numpy as np
import torch

from alfredfc.detector.runtime import RuntimeTrunk, as_tensors, require, save_whole

# backend name -> OpenVINO's inference precision hint (None: OpenVINO's default for the CPU)
PRECISIONS = {"openvino-f32": "f32", "openvino-bf16": "bf16", "openvino-int8": None}
XML = "trunk.xml"


class OpenVinoTrunk(RuntimeTrunk):
    """The trunk compiled by OpenVINO, in the backend's precision."""

    PACKAGES = ("openvino", "nncf")

    def _prepare(self, trunk, sample, calibration, cache) -> None:
        self._ov = require("openvino", self.backend)
        self._core = self._ov.Core()
        self._compiled: dict[tuple[int, ...], object] = {}
        self._model = self._load_or_make(trunk, sample, calibration, cache)

    def __call__(self, batch: torch.Tensor) -> list[torch.Tensor]:
        shape = tuple(batch.shape)
        compiled = self._compiled.get(shape)
        if compiled is None:
            model = self._model.clone()
            model.reshape({0: list(shape)})
            settings = {"INFERENCE_NUM_THREADS": self.threads, "PERFORMANCE_HINT": "LATENCY"}
            if PRECISIONS[self.backend] is not None:
                settings["INFERENCE_PRECISION_HINT"] = PRECISIONS[self.backend]
            compiled = self._core.compile_model(model, "CPU", settings)
            self._compiled[shape] = compiled
        outputs = compiled(np.ascontiguousarray(batch.numpy()))
        return as_tensors(outputs[i] for i in range(len(outputs)))

    def float_precision(self) -> str:
        """The precision OpenVINO runs the float layers in on this CPU."""
        hint = PRECISIONS[self.backend]
        return hint if hint is not None else self._core.get_property("CPU", "INFERENCE_PRECISION_HINT").get_type_name()

    def _load_or_make(self, trunk, sample, calibration, cache):
        if self.backend != "openvino-int8":
            return self._convert(trunk, sample)
        path = cache / XML if cache is not None else None
        if path is not None and path.is_file():
            return self._core.read_model(path)
        nncf = require("nncf", self.backend)
        batches = [np.ascontiguousarray(t.numpy()) for t in calibration()]
        quantised = nncf.quantize(
            self._convert(trunk, sample), nncf.Dataset(batches), subset_size=len(batches), fast_bias_correction=True
        )
        if path is not None:
            save_whole(path.parent, lambda folder: self._ov.save_model(quantised, folder / XML, compress_to_fp16=False))
        return quantised

    def _convert(self, trunk, sample):
        with torch.no_grad():
            return self._ov.convert_model(trunk, example_input=sample[:1].contiguous())
