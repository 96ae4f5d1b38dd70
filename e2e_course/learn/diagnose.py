"""What a trained model predicts on held-out frames, so a steering bias is diagnosed, not guessed
(notebook 04; the pipeline's report).

Closed-loop traces show *that* a model drifts; this shows *why* on the validation frames it
was never trained on: the histogram of predicted against labelled steering, and the mean
steering on straight stretches (frames where the expert held the wheel within 3 of 100 in its
lane-centre strategy), where a model that learned lopsided labels steers off zero.
"""
from __future__ import annotations

import numpy as np
import torch

from ..controls import STEERING_MAX, THROTTLE_MAX
from ..data.dataset import open_dataset
from ..data.preprocess import PreprocessConfig, preprocess_batch
from .checkpoint import load_model
from .features import Backbone, CacheSettings, cached_features
from .models import is_transfer

STRAIGHT_STEER = 3.0        # paper units: the expert's wheel within +-3 of 100 counts as straight


@torch.inference_mode()
def predict_frames(model, meta: dict, ds, indices, batch_size: int = 128, cache_dir=None) -> np.ndarray:
    """(N, 2) predictions in paper units for frames ``indices`` of ``ds``; a transfer model reads the
    cached features of its training run (computed if missing) and runs only its head."""
    config = PreprocessConfig.from_dict(meta["preprocess"])
    indices = np.asarray(indices, np.int64)
    device = next(model.parameters()).device
    if is_transfer(model):
        fs = cached_features(ds, Backbone(model.features, meta["weights"], net=meta["model_kind"]), config,
                             variants=("original",), settings=CacheSettings(cache_dir, progress=False, log=None))
        forward = lambda k: model.head(torch.from_numpy(fs.get("original", k).astype(np.float32)).to(device))  # noqa: E731
    else:
        forward = lambda k: model(preprocess_batch(ds.frames_at(k), config).to(device))  # noqa: E731
    out = [forward(indices[s:s + batch_size]).float().cpu().numpy() for s in range(0, len(indices), batch_size)]
    pred = np.concatenate(out) if out else np.zeros((0, 2), np.float32)
    return pred * np.array([STEERING_MAX, THROTTLE_MAX], np.float32)


def steering_bias(ds, indices, pred: np.ndarray) -> dict:
    """Predicted against labelled steering on ``indices``; the means on straight stretches."""
    indices = np.asarray(indices, np.int64)
    label = ds.controls[indices]
    straight = (ds.strategies[indices] == "lane_center") & (np.abs(label[:, 0]) <= STRAIGHT_STEER)
    return {"frames": int(len(indices)), "straight_frames": int(straight.sum()),
            "label_steering": label[:, 0].tolist(), "predicted_steering": pred[:, 0].tolist(),
            "straight_label_mean": float(label[straight, 0].mean()) if straight.any() else float("nan"),
            "straight_predicted_mean": float(pred[straight, 0].mean()) if straight.any() else float("nan"),
            "steering_rmse": float(np.sqrt(np.mean((pred[:, 0] - label[:, 0]) ** 2))) if len(indices) else float("nan")}


def diagnose_checkpoint(checkpoint, data, indices, cache_dir=None) -> dict:
    """:func:`steering_bias` of a checkpoint on frames ``indices`` of dataset ``data``."""
    ds = data if hasattr(data, "frames_at") else open_dataset(data)
    model, meta = load_model(checkpoint)
    return steering_bias(ds, indices, predict_frames(model, meta, ds, indices, cache_dir=cache_dir))
