"""Augmentation: flip, darken, shift, shadow, each ``(frame, controls) -> (frame, controls)``
(notebook 02).

``controls`` is a :class:`~e2e_course.controls.Controls` or a (2,) array ``[steering,
throttle]`` in paper units; the same type comes back. ``axis`` is the image axis that runs
across the car (its left/right): 0 (rows) for the course's top-down highway frames, whose
road ahead points right; 1 (columns) for a forward camera (the dashcam, the GTA V screen grab).
:func:`lateral_axis` picks it from a dataset's view.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..controls import STEERING_MAX, THROTTLE_MAX, Controls
from ..errors import CourseError

HIGHWAY_AXIS, CAMERA_AXIS = 0, 1


class AugmentError(CourseError, ValueError):
    """An augmentation setting out of its range (the message names the setting)."""


def lateral_axis(view: str) -> int:
    """The image axis across the car in a view's frames: 0 for the top-down views (``heading``,
    ``world``), 1 for a forward camera (``dashcam``, a GTA V ``screen``)."""
    return HIGHWAY_AXIS if view in ("heading", "world") else CAMERA_AXIS


def _split(controls):
    if isinstance(controls, Controls):
        return controls.steering, controls.throttle, True
    c = np.asarray(controls, dtype=np.float32)
    if c.shape != (2,):
        raise AugmentError(f"controls must be Controls or a (2,) [steering, throttle] array, got shape {c.shape}")
    return float(c[0]), float(c[1]), False


def _join(steering: float, throttle: float, as_controls: bool):
    if as_controls:
        return Controls.clipped(steering, throttle)
    return np.array([np.clip(steering, -STEERING_MAX, STEERING_MAX),
                     np.clip(throttle, -THROTTLE_MAX, THROTTLE_MAX)], np.float32)


def flip(frame: np.ndarray, controls, axis: int = HIGHWAY_AXIS):
    """Mirror the world left-right: steering negated, throttle unchanged."""
    s, t, kind = _split(controls)
    return np.ascontiguousarray(np.flip(frame, axis=axis)), _join(-s, t, kind)


def darken(frame: np.ndarray, controls, factor: float = 0.6):
    """Scale brightness by ``factor`` (0..1 darkens); labels unchanged."""
    if not 0.0 <= factor <= 4.0:
        raise AugmentError(f"darken factor={factor}: must lie in [0, 4]")
    table = np.clip(np.arange(256) * factor, 0, 255).astype(np.uint8)
    return cv2.LUT(frame, table), controls


def shift(frame: np.ndarray, controls, pixels: int, steer_per_px: float = 0.2, axis: int = HIGHWAY_AXIS):
    """Move the image ``pixels`` along ``axis`` (towards the car's right for > 0), edges
    replicated. The car then sits ``pixels`` left of where it was, so steering gains
    ``pixels * steer_per_px`` (paper units; peers use 0.2 per px, i.e. 0.002 normalised)."""
    s, t, kind = _split(controls)
    h, w = frame.shape[:2]
    m = np.float32([[1, 0, pixels], [0, 1, 0]]) if axis == 1 else np.float32([[1, 0, 0], [0, 1, pixels]])
    out = cv2.warpAffine(frame, m, (w, h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    return out, _join(s + pixels * steer_per_px, t, kind)


def shadow(frame: np.ndarray, controls, rng: np.random.Generator, strength: float = 0.5):
    """Darken the part of the frame on one side of a random line by ``strength``; labels unchanged."""
    h, w = frame.shape[:2]
    (x0, x1), (y0, y1) = rng.uniform(0, w, 2), (0.0, float(h))
    yy, xx = np.mgrid[0:h, 0:w]
    side = (xx - x0) * (y1 - y0) - (x1 - x0) * (yy - y0) > 0
    if rng.random() < 0.5:
        side = ~side
    out = frame.copy()
    out[side] = (out[side] * (1.0 - strength)).astype(np.uint8)
    return out, controls


@dataclass
class Augmenter:
    """Apply each augmentation with its probability: ``frame, controls = aug(frame, controls, rng)``.

    Defaults follow the paper (flip, darken); ``shift`` and ``shadow`` are opt-in (p = 0).
    """

    axis: int = HIGHWAY_AXIS
    p_flip: float = 0.5
    p_darken: float = 0.3
    darken_range: tuple = (0.4, 0.9)
    p_shift: float = 0.0
    shift_max_px: int = 6
    steer_per_px: float = 0.2
    p_shadow: float = 0.0
    shadow_strength: float = 0.5

    def __post_init__(self):
        for name in ("p_flip", "p_darken", "p_shift", "p_shadow"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise AugmentError(f"Augmenter.{name}={getattr(self, name)}: must be a probability in [0, 1]")
        lo, hi = self.darken_range
        if not 0.0 <= lo <= hi <= 4.0:
            raise AugmentError(f"Augmenter.darken_range={self.darken_range}: must be (low, high) with "
                               "0 <= low <= high <= 4")
        if self.axis not in (0, 1):
            raise AugmentError(f"Augmenter.axis={self.axis}: must be 0 (rows) or 1 (columns)")
        if self.shift_max_px < 0:
            raise AugmentError(f"Augmenter.shift_max_px={self.shift_max_px}: must be >= 0 pixels")
        if not 0.0 <= self.shadow_strength <= 1.0:
            raise AugmentError(f"Augmenter.shadow_strength={self.shadow_strength}: must be in [0, 1]")

    @classmethod
    def for_view(cls, view: str, **kw) -> "Augmenter":
        return cls(axis=lateral_axis(view), **kw)

    def __call__(self, frame: np.ndarray, controls, rng: np.random.Generator):
        if rng.random() < self.p_flip:
            frame, controls = flip(frame, controls, self.axis)
        if rng.random() < self.p_darken:
            frame, controls = darken(frame, controls, float(rng.uniform(*self.darken_range)))
        if rng.random() < self.p_shift:
            px = int(rng.integers(-self.shift_max_px, self.shift_max_px + 1))
            frame, controls = shift(frame, controls, px, self.steer_per_px, self.axis)
        if rng.random() < self.p_shadow:
            frame, controls = shadow(frame, controls, rng, self.shadow_strength)
        return frame, controls
