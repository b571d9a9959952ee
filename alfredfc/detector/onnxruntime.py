"""The ``onnxruntime-*`` detector backends: the detector's trunk exported to ONNX and run by ONNX Runtime on the CPU.

As for the OpenVINO backends, only the ``DetectorTrunk`` (the backbone + FPN and the RPN head's convolutions,
nearly all of the arithmetic) moves; anchors, proposals, NMS, RoI pooling and the box head stay torchvision's.
``onnxruntime-int8`` is ONNX Runtime's static quantisation (QDQ format: per-channel int8 weights, uint8 activations
with ranges from min/max over the calibration frames of the root being built), run by its CPU kernels on the int8
instructions (VNNI, AMX); ``onnxruntime-f32`` runs the exported float model (ONNX Runtime's CPU kernels have no
bfloat16 convolution). The exported model is traced at the sample's size with the batch and spatial sizes left
free; the quantised model is cached in ``cache`` (the caller keys it by the trunk's hash, see
``runtime.cache_key``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import torch

from alfredfc.detector.runtime import RuntimeTrunk, as_tensors, require, save_whole

MODEL = "trunk.onnx"


class OnnxRuntimeTrunk(RuntimeTrunk):
    """The trunk exported to ONNX (and quantised for int8), run by an ONNX Runtime CPU session."""

    PACKAGES = ("onnxruntime", "onnx")

    def _prepare(self, trunk, sample, calibration, cache) -> None:
        ort = require("onnxruntime", self.backend)
        if cache is None:  # made for this process only
            with tempfile.TemporaryDirectory() as work:
                model = self._load_or_make(trunk, sample, calibration, Path(work) / "model").read_bytes()
        else:
            model = self._load_or_make(trunk, sample, calibration, cache).read_bytes()
        options = ort.SessionOptions()
        options.intra_op_num_threads = self.threads
        options.inter_op_num_threads = 1
        self._session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])

    def __call__(self, batch: torch.Tensor) -> list[torch.Tensor]:
        return as_tensors(self._session.run(None, {"x": np.ascontiguousarray(batch.numpy())}))

    def float_precision(self) -> str:
        return "f32"

    def _load_or_make(self, trunk, sample, calibration, folder: Path) -> Path:
        if (folder / MODEL).is_file():
            return folder / MODEL

        def write(target: Path) -> None:
            exported = target / "float.onnx"
            self._export(trunk, sample, exported)
            if self.backend == "onnxruntime-int8":
                self._quantise(exported, calibration(), target / MODEL)
                exported.unlink()
            else:
                exported.rename(target / MODEL)

        save_whole(folder, write)
        return folder / MODEL

    @staticmethod
    def _export(trunk, sample, path: Path) -> None:
        free = {0: "batch", 2: "height", 3: "width"}
        with torch.no_grad():
            count = len(trunk(sample[:1].contiguous()))
            outputs = [f"out{i}" for i in range(count)]
            torch.onnx.export(
                trunk,
                (sample[:1].contiguous(),),
                str(path),
                input_names=["x"],
                output_names=outputs,
                dynamic_axes={"x": free, **dict.fromkeys(outputs, free)},
                opset_version=17,
                dynamo=False,
            )

    @staticmethod
    def _quantise(exported: Path, batches: list[torch.Tensor], path: Path) -> None:
        require("onnx", "onnxruntime-int8")
        from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
        from onnxruntime.quantization.shape_inference import quant_pre_process

        class Frames(CalibrationDataReader):
            def __init__(self):
                self._batches = iter(batches)

            def get_next(self):
                batch = next(self._batches, None)
                return None if batch is None else {"x": np.ascontiguousarray(batch.numpy())}

        prepared = exported.with_name("prepared.onnx")
        quant_pre_process(str(exported), str(prepared))
        quantize_static(
            str(prepared),
            str(path),
            Frames(),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
        )
        prepared.unlink()
