"""The driving forward through ONNX Runtime (learn/onnx_runtime.py): on a CPU the models it lists
predict what torch predicts, for any batch size, and a driver copied per lane shares the session."""
import copy

import numpy as np
import pytest
import torch

from e2e_course.data.preprocess import default_config
from e2e_course.drive.drivers.model import ModelDriver
from e2e_course.learn.checkpoint import make_meta
from e2e_course.learn.models import build_model
from e2e_course.learn.onnx_runtime import OnnxForward
from e2e_course.presets import ONNX_RUNTIME_MODELS

FRAME = (88, 200, 3)


def driver(kind, **options):
    """A driver of an untrained ``kind`` (speed and agreement do not depend on training)."""
    torch.manual_seed(0)
    model = build_model(kind)
    meta = make_meta(model, default_config(FRAME, "highway").to_dict(), "abc", 1, 0.1)
    return ModelDriver(checkpoint=None, model=model, meta=meta, **options)


def frames(k, seed=0):
    return list(np.random.default_rng(seed).integers(0, 255, (k, *FRAME), dtype=np.uint8))


@pytest.mark.parametrize("kind", ONNX_RUNTIME_MODELS)
def test_onnx_runtime_predicts_what_torch_predicts(kind):
    fast, plain = driver(kind), driver(kind, onnx_runtime=False)
    assert (fast.runtime, plain.runtime) == ("onnxruntime", "torch")
    for k in (1, 3, 5):                                    # the graph was exported at batch 1
        batch = frames(k, seed=k)
        assert np.allclose(fast.predict_batch(batch), plain.predict_batch(batch), atol=1e-5)
    assert isinstance(fast.onnx_forward, OnnxForward) and plain.onnx_forward is None


def test_a_lane_copy_shares_the_exported_session():
    original = driver("pilotnet")
    batch = frames(2)
    first = original.predict_batch(batch)
    twin = copy.deepcopy(original)
    assert twin.onnx_forward is original.onnx_forward
    assert np.array_equal(twin.predict_batch(batch), first)
