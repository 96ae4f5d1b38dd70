"""Driving controls in the paper's units (taught in notebook 01).

Steering runs -100 (full left) .. +100 (full right); throttle runs -60 .. +60, negative
values brake. These are the numbers the paper records from the Xbox pad and the numbers
every dataset, model and backend in this course exchange.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import CourseError

STEERING_MAX = 100.0
THROTTLE_MAX = 60.0


class ControlsError(CourseError, ValueError):
    """Controls that are NaN or outside the paper's ranges."""


def _check(name: str, value: float, limit: float, clip: bool) -> float:
    value = float(value)
    if math.isnan(value) or math.isinf(value):
        raise ControlsError(f"{name} must be a finite number, got {value}")
    if abs(value) > limit:
        if not clip:
            raise ControlsError(f"{name} must lie in [-{limit:g}, {limit:g}], got {value:g}")
        value = max(-limit, min(limit, value))
    return value


@dataclass(frozen=True)
class Controls:
    """One control command: ``steering`` in -100..100, ``throttle`` in -60..60 (negative = brake).

    Construction rejects NaN and out-of-range values; use :meth:`clipped` where saturation
    is the physical meaning (a stick pushed past its end, a model asking for too much).
    """

    steering: float = 0.0
    throttle: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "steering", _check("steering", self.steering, STEERING_MAX, clip=False))
        object.__setattr__(self, "throttle", _check("throttle", self.throttle, THROTTLE_MAX, clip=False))

    @classmethod
    def clipped(cls, steering: float, throttle: float) -> "Controls":
        """Saturate to the ranges (NaN still raises: it has no physical meaning)."""
        return cls(_check("steering", steering, STEERING_MAX, clip=True),
                   _check("throttle", throttle, THROTTLE_MAX, clip=True))

    @classmethod
    def from_normalized(cls, steering: float, throttle: float, clip: bool = False) -> "Controls":
        """From the [-1, 1] pair a network predicts."""
        make = cls.clipped if clip else cls
        return make(float(steering) * STEERING_MAX, float(throttle) * THROTTLE_MAX)

    def normalized(self) -> tuple[float, float]:
        """The [-1, 1] pair a network is trained on: (steering / 100, throttle / 60)."""
        return self.steering / STEERING_MAX, self.throttle / THROTTLE_MAX

    @property
    def braking(self) -> bool:
        return self.throttle < 0


NEUTRAL = Controls(0.0, 0.0)
FULL_BRAKE = Controls(0.0, -THROTTLE_MAX)
