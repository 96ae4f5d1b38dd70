"""A driving model's forward run by ONNX Runtime on a CPU: the same network and weights, exported
once per driver, two to four times faster than torch at the benchmark's batch sizes
(bench/onnx_runtime.py; the website's Scale page, docs/site/scale.md).
"""
from __future__ import annotations

import io
import warnings

import numpy as np
import torch

INPUT_NAME = "frames"


def export_onnx(model: torch.nn.Module, example: torch.Tensor) -> bytes:
    """``model`` as an ONNX graph whose batch size may vary (TorchScript exporter: a second or two)."""
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # the exporter's deprecation notice and trace warnings say nothing a learner can act on
        warnings.simplefilter("ignore")
        torch.onnx.export(model.eval(), (example,), buffer, dynamo=False, input_names=[INPUT_NAME],
                          dynamic_axes={INPUT_NAME: {0: "batch"}})
    return buffer.getvalue()


class OnnxForward:
    """Call it like the model: a (K, 3, H, W) float tensor in, the model's (K, 2) output out."""

    def __init__(self, model: torch.nn.Module, example: torch.Tensor, threads: int = 1):
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
        options.log_severity_level = 3          # errors only
        self.session = onnxruntime.InferenceSession(export_onnx(model, example), options,
                                                    providers=["CPUExecutionProvider"])

    def __deepcopy__(self, memo) -> OnnxForward:
        return self     # a session is read-only once made: lanes driven side by side can share it

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        frames = np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float32)
        return torch.from_numpy(self.session.run(output_names=None, input_feed={INPUT_NAME: frames})[0])
