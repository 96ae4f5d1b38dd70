"""What ``collect`` records, as one frozen, checked value (``e2e-course collect``; notebook 01).

:meth:`CollectConfig.from_preset` fills it from a preset (:mod:`e2e_course.presets`) and the
caller's overrides; every field is checked when the config is made, before anything is recorded,
and a bad one is a one-line :class:`~e2e_course.data.dataset.DatasetError` naming the option.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

from ..data.dataset import FRAME_ENCODINGS, META_DTYPE, DatasetError
from ..drive.drivers.expert import parse_mix
from ..presets import DEFAULT_VIEW, MAX_SEED, MAX_SIDE_CAMERA_M, default_workers, get_preset
from ..sim.camera import Camera
from ..sim.scenarios import CONDITIONS
from ..sim.views import TOPDOWN_SHAPE, VIEWS

LABEL_MODES = ("corrective", "executed")
MAX_WORKERS = 64


@dataclass(frozen=True)
class CollectConfig:
    """A recording of the scripted expert: how many frames, from which seed, in what world.

    Episodes start on seeds ``seed, seed + 1, ...`` (after the seeds already recorded) and cycle
    ``conditions`` (names of :data:`~e2e_course.sim.scenarios.CONDITIONS`); ``scenario`` settings override
    the conditions' and the preset's traffic. ``side_cameras=d`` also records cameras ``d`` m left
    and right (dashcam view); their frames count towards ``frames``. ``workers``: simulator
    processes recording at once (worker ``k`` drives episodes ``k, k + N, ...``).
    """

    frames: int
    episode_seconds: float
    vehicles_count: int
    conditions: tuple = ("course",)
    seed: int = 0
    mix: dict = field(default_factory=dict)
    label_mode: str = "corrective"
    view: str = DEFAULT_VIEW
    scenario: dict = field(default_factory=dict)
    side_cameras: float | None = None
    workers: int = 1
    frame_encoding: str | None = None
    flush_seconds: float = 1.0
    progress: bool = True

    @classmethod
    def from_preset(cls, preset=None, **overrides) -> CollectConfig:
        """The preset's recording (``frames``, ``episode_seconds``, traffic, conditions, side cameras in
        the dashcam view, one worker per core up to 4) with ``overrides`` that are not None;
        ``side_cameras=0`` turns the side cameras off."""
        p = get_preset(preset)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise DatasetError(f"collect: unknown setting {unknown[0]!r}; expected one of {', '.join(sorted(known))}")
        given = {k: v for k, v in overrides.items() if v is not None}
        view = given.get("view", DEFAULT_VIEW)
        base = {"frames": p.collect_frames, "episode_seconds": p.episode_seconds, "vehicles_count": p.vehicles_count,
                "conditions": p.collect_conditions, "workers": default_workers(),
                "side_cameras": p.side_cameras_m if view == "dashcam" else None}
        return cls(**{**base, **given})

    def __post_init__(self):
        set_ = object.__setattr__.__get__(self)
        set_("frames", _whole(self.frames, "--frames", 1))
        set_("seed", _whole(self.seed, "--seed", 0, MAX_SEED))
        set_("workers", _whole(self.workers, "--workers", 1, MAX_WORKERS))
        set_("vehicles_count", _whole(self.vehicles_count, "vehicles_count", 0))
        set_("episode_seconds", _positive(self.episode_seconds, "episode_seconds"))
        set_("flush_seconds", _positive(self.flush_seconds, "flush_seconds"))
        set_("conditions", check_conditions(self.conditions))
        set_("mix", parse_mix(self.mix or None))
        set_("scenario", dict(self.scenario or {}))
        if self.label_mode not in LABEL_MODES:
            raise DatasetError(f"--labels must be one of {', '.join(LABEL_MODES)}, got {self.label_mode!r}")
        if self.view not in VIEWS:
            raise DatasetError(f"--view must be one of {', '.join(VIEWS)}, got {self.view!r}")
        if self.frame_encoding not in (None, *FRAME_ENCODINGS):
            raise DatasetError(f"--frame-encoding must be one of {', '.join(FRAME_ENCODINGS)}, "
                               f"got {self.frame_encoding!r}")
        set_("side_cameras", _side_cameras(self.side_cameras, self.view))

    def frame_bytes(self) -> int:
        """Bytes one raw frame takes on disk with its label and metadata row."""
        h, w, c = (Camera.height, Camera.width, 3) if self.view == "dashcam" else TOPDOWN_SHAPE
        return h * w * c + 8 + META_DTYPE.itemsize

    def but(self, **changes) -> CollectConfig:
        """The same config with ``changes`` (checked again)."""
        return replace(self, **changes)


def _whole(value, option: str, low: int, high: int | None = None) -> int:
    """``value`` as an int in ``low..high``, else a one-line error naming ``option``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise DatasetError(f"{option} must be a whole number, got {value!r}")
    value = int(value)
    if value < low or (high is not None and value > high):
        wanted = f"at least {low}" if high is None else f"from {low} to {high}"
        raise DatasetError(f"{option} must be {wanted}, got {value}")
    return value


def _positive(value, option: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise DatasetError(f"{option} must be a positive number of seconds, got {value!r}")
    return float(value)


def _side_cameras(value, view: str) -> float | None:
    if value is None or value == 0:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= MAX_SIDE_CAMERA_M:
        raise DatasetError(f"--side-cameras must be an offset in metres from 0 to {MAX_SIDE_CAMERA_M:g}, got {value!r}")
    if view != "dashcam":
        raise DatasetError(f"--side-cameras needs --view dashcam (the side cameras are dashcams), got --view {view}")
    return float(value)


def check_conditions(names) -> tuple:
    """Condition names (a list or ``"course,dense traffic"``) checked against :data:`CONDITIONS`."""
    names = tuple(n.strip() for n in names.split(",")) if isinstance(names, str) else tuple(names)
    unknown = [n for n in names if n not in CONDITIONS]
    if unknown or not names:
        raise DatasetError(f"--conditions: unknown condition {unknown[0] if unknown else names!r}; "
                           f"expected names from: {', '.join(CONDITIONS)}")
    return names
