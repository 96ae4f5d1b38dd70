"""Arguments several commands share, with their defaults from :mod:`e2e_course.presets`, and the
range of every numeric option: argparse ``type=`` checks that refuse a value out of range while the
command line is parsed, before any work starts (``e2e-course CMD: error: argument --frames: must be
a whole number in [1, 10000000], got '0'``)."""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from ..controls import THROTTLE_MAX
from ..presets import (
    CONSTANT_THROTTLE,
    DEFAULT_VIEW,
    ENV_VAR,
    MAX_ITERATIONS,
    MAX_SEED,
    MAX_SIDE_CAMERA_M,
    PRESETS,
    STEERING_GAIN,
    THROTTLE_CAP,
)

VIEW_CHOICES = ("dashcam", "heading", "world")


@dataclass(frozen=True)
class NumberRange:
    """An argparse ``type=``: text -> int (``whole``) or float in ``[lo, hi]``; ``lo_open``: lo itself
    is out (a value that must be above it)."""

    lo: float
    hi: float
    whole: bool = True
    lo_open: bool = False

    def describe(self) -> str:
        kind = "a whole number" if self.whole else "a number"
        return f"{kind} in {'(' if self.lo_open else '['}{_plain(self.lo)}, {_plain(self.hi)}]"

    def __call__(self, text: str):
        try:
            value = int(text) if self.whole else float(text)
        except ValueError:
            value = None
        above_lo = value is not None and (value > self.lo if self.lo_open else value >= self.lo)
        if not (above_lo and value <= self.hi and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {text!r}")
        return value


def _plain(x: float) -> str:
    """36000 and 4294967295 as written, not 4.29497e+09."""
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


# Ranges of the options (one home). Seeds: numpy's limit. Durations: the scenario's ``duration``.
SEED = NumberRange(0, MAX_SEED)
FRAMES = NumberRange(1, 10_000_000)
EPISODES = NumberRange(1, 10_000)
SECONDS = NumberRange(1.0, 36_000.0, whole=False)
PROCESSES = NumberRange(1, 64)
LOCKSTEP_BATCH = NumberRange(1, 64)
LOADER_WORKERS = NumberRange(0, 64)
EPOCHS = NumberRange(1, 10_000)
BATCH_SIZE = NumberRange(1, 65_536)
LEARNING_RATE = NumberRange(0.0, 1.0, whole=False, lo_open=True)
ROUNDS = NumberRange(0, MAX_ITERATIONS)
GAIN = NumberRange(0.0, 10.0, whole=False, lo_open=True)
FRACTION = NumberRange(0.0, 1.0, whole=False, lo_open=True)
THROTTLE = NumberRange(-THROTTLE_MAX, THROTTLE_MAX, whole=False)
SIDE_OFFSET_M = NumberRange(0.0, MAX_SIDE_CAMERA_M, whole=False)
FPS = NumberRange(0.0, 120.0, whole=False, lo_open=True)
MINUTES = NumberRange(0.0, 599.0, whole=False, lo_open=True)  # +5 s run-in stays within the scenario's duration
PIXELS = NumberRange(1, 16_384)
SCREEN_OFFSET = NumberRange(0, 16_384)
EXPLAIN_FRAMES = NumberRange(1, 1_000)
LIVE_SECONDS = NumberRange(0.0, 3_600.0, whole=False)        # 0: until quit
JOYSTICK_INDEX = NumberRange(0, 63)
DEADZONE = NumberRange(0.0, 0.95, whole=False)               # past 0.95 the stick has no travel left


def frame_size(text: str) -> tuple[int, int]:
    """An argparse ``type=``: ``"320x180"`` -> (320, 180), each side in :data:`PIXELS`."""
    try:
        width, height = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"wants WIDTHxHEIGHT, e.g. 320x180, got {text!r}") from None
    if not (PIXELS.lo <= width <= PIXELS.hi and PIXELS.lo <= height <= PIXELS.hi):
        raise argparse.ArgumentTypeError(f"wants WIDTH and HEIGHT each in [{PIXELS.lo}, {PIXELS.hi}], got {text!r}")
    return width, height


class RegionAction(argparse.Action):
    """``--region LEFT TOP WIDTH HEIGHT``: offsets in :data:`SCREEN_OFFSET`, sizes in :data:`PIXELS`."""

    ranges = (SCREEN_OFFSET, SCREEN_OFFSET, PIXELS, PIXELS)

    def __call__(self, parser, namespace, values, option_string=None):
        for name, value, allowed in zip(self.metavar, values, self.ranges):
            if not allowed.lo <= value <= allowed.hi:
                raise argparse.ArgumentError(self, f"{name} must be {allowed.describe()}, got {value}")
        setattr(namespace, self.dest, tuple(values))


def whole_number(text: str) -> int:
    """An argparse ``type=`` for the slots of an option whose action checks their ranges."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be whole numbers, got {text!r}") from None


def add_region(p, help_: str) -> None:
    p.add_argument("--region", type=whole_number, nargs=4, action=RegionAction,
                   metavar=("LEFT", "TOP", "WIDTH", "HEIGHT"), help=help_)


def add_preset(p) -> None:
    p.add_argument("--preset", choices=list(PRESETS), default=None,
                   help=f"run size (default ${ENV_VAR} or laptop)")


def add_view(p) -> None:
    p.add_argument("--view", choices=VIEW_CHOICES, default=DEFAULT_VIEW,
                   help=f"camera of the highway backend (default {DEFAULT_VIEW})")


def add_inference(p) -> None:
    """The paper's inference rule: steering gain and throttle cap."""
    p.add_argument("--gain", type=GAIN, default=STEERING_GAIN, help=f"steering gain (paper {STEERING_GAIN})")
    p.add_argument("--throttle-cap", type=FRACTION, default=THROTTLE_CAP,
                   help=f"throttle cap as a fraction of full (paper {THROTTLE_CAP}: at most "
                        f"{THROTTLE_CAP * 60:g} of 60)")


def add_scenario(p) -> None:
    p.add_argument("--scenario-config", metavar="JSON",
                   help='scenario settings: a JSON file or inline object, e.g. \'{"lanes_count": 3, '
                        '"vehicles_count": 30}\' (the settings table: docs/site/benchmark.md)')


def add_constant_throttle(p) -> None:
    p.add_argument("--constant-throttle", type=THROTTLE, default=CONSTANT_THROTTLE,
                   help=f"throttle of the constant baseline (default {CONSTANT_THROTTLE:g}: about 25 m/s)")


def add_progress(p) -> None:
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
