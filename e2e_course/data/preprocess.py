"""The one pre-processing function: crop, resize to 200x66, YUV, normalise (notebook 02).

Training (:mod:`e2e_course.data.loader`), the model driver and the GTA V backend all call
:func:`preprocess` with the :class:`PreprocessConfig` stored in the checkpoint, so driving
cannot see different pixels from training.

The steps, in order, for an RGB uint8 frame (H, W, 3):

1. crop rows ``top:bottom`` and columns ``left:right`` (``None`` = the frame edge);
2. resize to ``out_width x out_height`` with ``cv2.INTER_AREA`` (skipped if already that size);
3. colour: ``"yuv"`` is ``cv2.COLOR_RGB2YUV`` (Y 0..255, U and V centred on 128), ``"rgb"``
   and ``"rgb_imagenet"`` keep RGB;
4. normalise every channel ``c`` as ``(value - mean[c]) / std[c]`` on the 0..255 values.
   ``yuv`` and ``rgb`` default to mean = std = 127.5, i.e. ``value / 127.5 - 1`` in [-1, 1]
   (PilotNet); ``rgb_imagenet`` defaults to ImageNet's mean (0.485, 0.456, 0.406) x 255 and
   std (0.229, 0.224, 0.225) x 255 (a pretrained VGG backbone);
5. channels first: a float32 tensor (3, out_height, out_width).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import cv2
import numpy as np
import torch

from ..errors import CourseError
from ..sim.camera import Camera
from .dataset import dataset_view

COLOURS = ("yuv", "rgb", "rgb_imagenet")
IMAGENET_MEAN = (0.485 * 255, 0.456 * 255, 0.406 * 255)
IMAGENET_STD = (0.229 * 255, 0.224 * 255, 0.225 * 255)
GTA_SKY_FRACTION = 0.4       # screen grab: the top 40% is sky and trees


class PreprocessError(CourseError, ValueError):
    """A pre-processing setting or an input frame that cannot work."""


@dataclass(frozen=True)
class PreprocessConfig:
    """Crop box in pixels of the recorded frame, output size, colour space, normalisation."""

    top: int | None = None
    bottom: int | None = None
    left: int | None = None
    right: int | None = None
    out_width: int = 200
    out_height: int = 66
    colour: str = "yuv"
    mean: tuple | None = None        # per channel, on 0..255 values; None = the colour's default
    std: tuple | None = None

    def __post_init__(self):
        if self.colour not in COLOURS:
            raise PreprocessError(f"colour must be one of {COLOURS}, got {self.colour!r}")
        for name in ("top", "bottom", "left", "right"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or int(v) != v or v < 0):
                raise PreprocessError(f"crop {name} must be a pixel index >= 0 or None, got {v!r}")
            if v is not None:
                object.__setattr__(self, name, int(v))
        for name in ("out_width", "out_height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise PreprocessError(f"{name} must be a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        imagenet = self.colour == "rgb_imagenet"
        for name, default in (("mean", IMAGENET_MEAN if imagenet else (127.5,) * 3),
                              ("std", IMAGENET_STD if imagenet else (127.5,) * 3)):
            v = getattr(self, name)
            v = default if v is None else v
            try:
                v = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise PreprocessError(f"{name} must be 3 numbers, got {v!r}") from None
            if len(v) != 3 or not all(np.isfinite(v)):
                raise PreprocessError(f"{name} must be 3 finite numbers, got {v!r}")
            if name == "std" and min(v) <= 0:
                raise PreprocessError(f"std must be positive, got {v!r}")
            object.__setattr__(self, name, v)

    def to_dict(self) -> dict:
        """Plain JSON-able dict (stored in every checkpoint)."""
        d = asdict(self)
        d["mean"], d["std"] = list(self.mean), list(self.std)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PreprocessConfig":
        if not isinstance(d, dict):
            raise PreprocessError(f"pre-processing config must be a dict, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise PreprocessError(f"pre-processing config: unknown field(s) {unknown}; expected {sorted(known)}")
        return cls(**d)

    def crop_box(self, frame_shape) -> tuple[int, int, int, int]:
        """(top, bottom, left, right) resolved for ``frame_shape``; raises if outside the frame."""
        h, w = int(frame_shape[0]), int(frame_shape[1])
        top = 0 if self.top is None else self.top
        bottom = h if self.bottom is None else self.bottom
        left = 0 if self.left is None else self.left
        right = w if self.right is None else self.right
        if bottom > h or right > w or top >= bottom or left >= right:
            raise PreprocessError(
                f"crop region rows {top}:{bottom}, columns {left}:{right} (settings top/bottom/left/right) "
                f"does not fit a {h}x{w} frame (need 0 <= top < bottom <= {h}, 0 <= left < right <= {w})")
        return top, bottom, left, right

    @property
    def output_shape(self) -> tuple[int, int, int]:
        return 3, self.out_height, self.out_width


def default_config(frame_shape, view: str = "dashcam", colour: str = "yuv") -> PreprocessConfig:
    """The course's crop for a view's frames (notebook 02 shows each).

    ``dashcam``: the paper's crop, removing the sky down to a few rows above the horizon
    (rows 22..88 of a 200x88 frame: already 200x66). ``heading``/``world`` (top-down): drop the
    32 columns behind the car (columns 32..232 of a 66x232 frame). ``screen`` (a GTA V grab):
    drop the top 40% (sky, trees); for 16:9 what remains has PilotNet's 3:1 aspect. Anything
    else: the whole frame.
    """
    h, w = int(frame_shape[0]), int(frame_shape[1])
    if view == "dashcam":
        top, bottom = Camera(width=w, height=h).crop_rows()
        return PreprocessConfig(top=top, bottom=bottom, colour=colour)
    if view in ("heading", "world"):
        keep = min(w, int(round(h * 200 / 66)))      # 200x66 aspect, the columns ahead of the car
        return PreprocessConfig(left=w - keep, colour=colour)
    if view == "screen":
        return PreprocessConfig(top=int(round(h * GTA_SKY_FRACTION)), colour=colour)
    return PreprocessConfig(colour=colour)


def config_for_dataset(ds, colour: str = "yuv") -> PreprocessConfig:
    """:func:`default_config` for an opened :class:`~e2e_course.data.dataset.DrivingDataset`."""
    return default_config(ds.frame_shape, dataset_view(ds.manifest), colour=colour)


def _check_frames(frames: np.ndarray, what: str) -> None:
    if not isinstance(frames, np.ndarray):
        raise PreprocessError(f"{what} must be a numpy uint8 array, got {type(frames).__name__}")
    if frames.dtype != np.uint8:
        raise PreprocessError(f"{what} must be uint8 RGB (0..255), got dtype {frames.dtype}")


def preprocess_batch(frames: np.ndarray, config: PreprocessConfig) -> torch.Tensor:
    """(N, H, W, 3) uint8 RGB frames -> float32 tensor (N, 3, out_height, out_width)."""
    _check_frames(frames, "frames")
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise PreprocessError(f"frames must have shape (N, H, W, 3), got {frames.shape}")
    top, bottom, left, right = config.crop_box(frames.shape[1:])
    n, oh, ow = len(frames), config.out_height, config.out_width
    x = frames[:, top:bottom, left:right]
    if x.shape[1:3] != (oh, ow):
        x = np.stack([cv2.resize(f, (ow, oh), interpolation=cv2.INTER_AREA) for f in x]) if n else \
            np.zeros((0, oh, ow, 3), np.uint8)
    x = np.ascontiguousarray(x)
    if config.colour == "yuv" and n:
        # cvtColor is per pixel, so the batch is converted as one tall image
        x = cv2.cvtColor(x.reshape(n * oh, ow, 3), cv2.COLOR_RGB2YUV).reshape(n, oh, ow, 3)
    out = np.ascontiguousarray(x.transpose(0, 3, 1, 2)).astype(np.float32)
    out -= np.asarray(config.mean, np.float32)[:, None, None]
    out /= np.asarray(config.std, np.float32)[:, None, None]
    return torch.from_numpy(out)


def preprocess(frame: np.ndarray, config: PreprocessConfig) -> torch.Tensor:
    """One (H, W, 3) uint8 RGB frame -> float32 tensor (3, 66, 200); the same pixels as
    :func:`preprocess_batch` gives for that frame."""
    _check_frames(frame, "frame")
    if frame.ndim != 3 or frame.shape[-1] != 3:
        raise PreprocessError(f"frame must have shape (H, W, 3) RGB, got {frame.shape}")
    return preprocess_batch(frame[None], config)[0]


def to_display(x: torch.Tensor | np.ndarray, config: PreprocessConfig) -> np.ndarray:
    """Undo the normalisation: (3, h, w) network input -> (h, w, 3) float 0..255 channels
    (YUV stays YUV); for plotting what the network sees."""
    x = np.asarray(x, dtype=np.float32)
    return (x.transpose(1, 2, 0) * np.asarray(config.std, np.float32) + np.asarray(config.mean, np.float32))
