"""The trained model as a driver (notebook 04; the GTA V loop of notebook 05 uses it too).

It pre-processes every frame with the checkpoint's own configuration, predicts normalised
[steering, throttle], scales to paper units, multiplies steering by ``steering_gain`` (the
paper's 1.5) and caps throttle at ``throttle_cap`` of full (the paper's 60 %). A prediction
that is not finite brakes fully and ends the episode as a failure instead of crashing.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from ...controls import FULL_BRAKE, STEERING_MAX, THROTTLE_MAX, Controls
from ...data.preprocess import PreprocessConfig, PreprocessError, preprocess
from ...errors import CourseError
from ...learn.checkpoint import load_model
from ...learn.device import pick_device
from ...learn.onnx_runtime import OnnxForward
from ...presets import ONNX_RUNTIME_MODELS, STEERING_GAIN, THROTTLE_CAP
from .base import Driver, DriverOutput, DriverSettingError

TORCH_THREADS = torch.get_num_threads()      # torch's own count in this process, before any driver set one


class ModelMismatchError(CourseError, ValueError):
    """A checkpoint that cannot drive this backend (pre-processing or frame size)."""


class ModelDriver(Driver):
    name = "model"
    shares_episodes = True         # reset only checks the backend; a step keeps nothing for the next

    def __init__(self, checkpoint, steering_gain: float = STEERING_GAIN, throttle_cap: float = THROTTLE_CAP, device=None,
                 model=None, meta=None, cpu_threads: int | None = None, onnx_runtime: bool | None = None):
        if model is None:
            device = pick_device(device)
            model, meta = load_model(checkpoint, device=device)
        if not 0 < throttle_cap <= 1:
            raise DriverSettingError(f"throttle_cap={throttle_cap}: must be a fraction of full throttle in (0, 1]")
        if cpu_threads is not None and cpu_threads < 0:
            raise DriverSettingError(f"cpu_threads={cpu_threads}: must be >= 0 (0: torch's own count)")
        self.model, self.meta = model.eval(), meta
        self.device = next(model.parameters()).device
        self.config = PreprocessConfig.from_dict(meta["preprocess"])
        self.kind = meta["model_kind"]
        self.name = self.kind
        self.steering_gain, self.throttle_cap = float(steering_gain), float(throttle_cap)
        self.last_raw = (math.nan, math.nan)
        # At batch 1 PilotNet and EfficientNet-Lite0 gain little from more threads, and OpenMP threads that
        # spin while the simulator (or anything else) holds a core slow PilotNet down many times over; VGG-19
        # is big enough to profit from every core (bench/drive.py). None: 1 thread for the first two, torch's
        # own for VGG-19. Set once per episode (reset), not per step: torch's count is process-wide.
        self.cpu_threads = cpu_threads if cpu_threads is not None else (0 if self.kind == "vgg19" else 1)
        onnx = onnx_runtime if onnx_runtime is not None else self.kind in ONNX_RUNTIME_MODELS
        self.runtime = "onnxruntime" if onnx and self.device.type == "cpu" else "torch"
        self.onnx_forward: OnnxForward | None = None       # exported on the first frame

    def use_threads(self) -> None:
        """Give torch this driver's CPU thread count (``cpu_threads``; 0: torch's own); on a GPU, nothing."""
        if self.device.type == "cpu":
            torch.set_num_threads(self.cpu_threads or TORCH_THREADS)

    def check_backend(self, backend) -> None:
        """Fail before driving if this checkpoint cannot take the backend's frames: another view,
        another frame size or backend, or a crop that does not fit."""
        trained_view, view = self.meta.get("view"), getattr(backend, "view", None)
        if trained_view is not None and view is not None and trained_view != view:
            raise ModelMismatchError(f"checkpoint was trained on the {trained_view!r} view, the backend shows "
                                     f"{view!r}; drive with --view {trained_view} or train on {view} frames")
        trained = self.meta.get("frame_shape")
        if trained is not None and tuple(trained) != tuple(backend.frame_shape):
            raise ModelMismatchError(f"checkpoint was trained on frames {tuple(trained)}, backend "
                                     f"{backend.name!r} makes {tuple(backend.frame_shape)}")
        trained_backend = self.meta.get("backend")
        if trained_backend is not None and trained_backend != backend.name:
            raise ModelMismatchError(f"checkpoint was trained on {trained_backend!r} data, not {backend.name!r}")
        try:
            preprocess(np.zeros(backend.frame_shape, np.uint8), self.config)
        except PreprocessError as exc:
            raise ModelMismatchError(f"checkpoint pre-processing does not fit {backend.name!r} frames "
                                     f"{tuple(backend.frame_shape)}: {exc}") from None

    def reset(self, seed=None, backend=None) -> None:
        if backend is not None:
            self.check_backend(backend)
        self.use_threads()

    def controls_from_prediction(self, steering_norm: float, throttle_norm: float) -> DriverOutput:
        """Gain, cap and clipping applied to one normalised prediction (tested on its own)."""
        if not (math.isfinite(steering_norm) and math.isfinite(throttle_norm)):
            return DriverOutput(FULL_BRAKE, strategy="model", stop=True, failure=True)
        steering = steering_norm * STEERING_MAX * self.steering_gain
        throttle = min(throttle_norm * THROTTLE_MAX, self.throttle_cap * THROTTLE_MAX)
        return DriverOutput(Controls.clipped(steering, throttle), strategy="model")

    def predict(self, frame: np.ndarray) -> tuple[float, float]:
        steering, throttle = self.predict_batch([frame])[0]
        return float(steering), float(throttle)

    @torch.inference_mode()
    def predict_batch(self, frames) -> np.ndarray:
        """Normalised [steering, throttle] of each frame, (K, 2), from one forward of the K frames."""
        x = torch.stack([preprocess(f, self.config) for f in frames]).to(self.device)
        return self.forward(x).float().cpu().numpy()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The network's output for a batch, by ``self.runtime``: ONNX Runtime on a CPU for the models
        in ``ONNX_RUNTIME_MODELS`` (the same outputs to float rounding, a faster forward), else torch."""
        if self.runtime == "torch":
            return self.model(x)
        if self.onnx_forward is None:
            self.onnx_forward = OnnxForward(self.model, x[:1], self.cpu_threads or 1)
        return self.onnx_forward(x)

    def act(self, obs) -> DriverOutput:
        self.last_raw = self.predict(obs.frame)
        return self.controls_from_prediction(*self.last_raw)

    def act_batch(self, observations) -> list[DriverOutput]:
        raw = self.predict_batch([o.frame for o in observations])
        self.last_raw = (float(raw[-1, 0]), float(raw[-1, 1]))
        return [self.controls_from_prediction(float(s), float(t)) for s, t in raw]
