"""Drivers turn observations into controls (notebook 01: expert; 04: model; 05: gamepad)."""
from __future__ import annotations

from dataclasses import dataclass

from ...controls import Controls
from ...errors import CourseError
from ...presets import CONSTANT_THROTTLE
from ..backends.base import Observation


class DriverSettingError(CourseError, ValueError):
    """A driver setting out of its range (the message names the setting)."""


@dataclass
class DriverOutput:
    """What a driver decided this step.

    ``controls`` go to the car. ``label`` is what a recorder stores as the training target
    when it differs from what was executed (the expert's corrective steering during an
    intended drift); ``None`` means "the executed controls are the label".
    """

    controls: Controls
    strategy: str = "lane_center"
    label: Controls | None = None
    stop: bool = False           # the driver wants the episode to end (quit button, NaN model)
    failure: bool = False        # ...and that counts as a failure of the driver (NaN model output)

    @property
    def target(self) -> Controls:
        return self.label if self.label is not None else self.controls


class Driver:
    """Base class: override :meth:`act`; :meth:`reset` is called at every episode start.

    ``shares_episodes``: one instance can drive several episodes at once (it keeps nothing from
    step to step), so the lockstep runner asks it for all of them in one :meth:`act_batch` call;
    a driver with per-step state (the expert's segments, DAgger's draws) gets a copy per episode
    driven side by side (notebook 04).
    """

    name = "driver"
    shares_episodes = False

    def reset(self, seed: int | None = None, backend=None) -> None:
        pass

    def act(self, obs: Observation) -> DriverOutput:
        raise NotImplementedError

    def act_batch(self, observations: list[Observation]) -> list[DriverOutput]:
        """One decision per observation, each from another episode; override it with a batched
        version (a model's one forward for all)."""
        return [self.act(o) for o in observations]

    def batch_partner(self) -> Driver | None:
        """A ``shares_episodes`` driver whose decision this one builds on (DAgger's model): the
        lockstep runner asks it once for every lane (one batched forward), then each lane's copy of
        this driver :meth:`act_after` it. None: this driver decides alone."""
        return None

    def act_after(self, obs: Observation, partner: DriverOutput) -> DriverOutput:
        """This driver's decision given its :meth:`batch_partner`'s decision ``partner`` on ``obs``."""
        raise NotImplementedError


class ConstantDriver(Driver):
    """Always the same controls: the evaluation baseline that shows what "no skill" scores.
    The default throttle (23) holds about 25 m/s on the highway backend, like the expert."""

    name = "constant"
    shares_episodes = True

    def __init__(self, steering: float = 0.0, throttle: float = CONSTANT_THROTTLE):
        self.controls = Controls(steering, throttle)

    def act(self, obs: Observation) -> DriverOutput:
        return DriverOutput(self.controls, strategy="model")
