"""Arguments several commands share, with their defaults from :mod:`e2e_course.presets`."""
from __future__ import annotations

from ..presets import (
    CONSTANT_THROTTLE,
    DEFAULT_VIEW,
    ENV_VAR,
    PRESETS,
    STEERING_GAIN,
    THROTTLE_CAP,
)

VIEW_CHOICES = ("dashcam", "heading", "world")


def add_preset(p) -> None:
    p.add_argument("--preset", choices=list(PRESETS), default=None,
                   help=f"run size (default ${ENV_VAR} or laptop)")


def add_view(p) -> None:
    p.add_argument("--view", choices=VIEW_CHOICES, default=DEFAULT_VIEW,
                   help=f"camera of the highway backend (default {DEFAULT_VIEW})")


def add_inference(p) -> None:
    """The paper's inference rule: steering gain and throttle cap."""
    p.add_argument("--gain", type=float, default=STEERING_GAIN, help=f"steering gain (paper {STEERING_GAIN})")
    p.add_argument("--throttle-cap", type=float, default=THROTTLE_CAP,
                   help=f"throttle cap as a fraction of full (paper {THROTTLE_CAP}: at most "
                        f"{THROTTLE_CAP * 60:g} of 60)")


def add_scenario(p) -> None:
    p.add_argument("--scenario-config", metavar="JSON",
                   help='scenario settings: a JSON file or inline object, e.g. \'{"lanes_count": 3, '
                        '"vehicles_count": 30}\' (the settings table is in the README)')


def add_constant_throttle(p) -> None:
    p.add_argument("--constant-throttle", type=float, default=CONSTANT_THROTTLE,
                   help=f"throttle of the constant baseline (default {CONSTANT_THROTTLE:g}: about 25 m/s)")


def add_progress(p) -> None:
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
