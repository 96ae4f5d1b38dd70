"""A person watches the model drive and takes over: human-gated DAgger (Kelly et al. 2019; notebook 05).

:class:`SupervisedDriver` wraps the model's driver and the person's. Every step the person's
driver reads its input (a pad, the keyboard, or the scripted expert standing in for a
person), and a :class:`TakeoverRule` says who drives. While the person drives, the output
is the person's controls tagged ``"takeover"``: exactly the states the model got wrong,
with a person's answer to each, which is what DAgger adds to the training data
(``e2e-course drive --record-takeovers DIR`` writes only those frames). Otherwise the
model's output goes through unchanged.

Two rules:

* :class:`InputTakeover` (pad and keyboard): any input beyond the person's dead zone takes
  over (a stick or trigger past 30 % of full, as the GTA V supervisor's takeover threshold,
  or any driving key); letting go for ``idle_seconds`` hands back.
* :class:`ExpertTakeover` (highway-env only, it reads the ground truth): the expert takes
  over when the car drifts more than ``max_offset`` from the lane centre or closes on the
  car ahead with less than ``min_ttc`` seconds to collision, and hands back once the car is
  centred (``centred``) and steady (``max_heading``) for ``steady_seconds``.
"""
from __future__ import annotations

from ..backends.base import Observation
from .base import Driver, DriverOutput

TAKEOVER = "takeover"
_EPS = 1e-6          # clock times are sums of 1/fps steps: 15 steps of 1/15 s may fall short of 1 s


class TakeoverRule:
    """Decides each step whether the person drives. Override :meth:`update`."""

    def reset(self) -> None:
        pass

    def update(self, in_control: bool, obs: Observation, person: Driver, person_out: DriverOutput) -> bool:
        """Whether the person drives this step, given whether they drove the last one."""
        raise NotImplementedError

    def describe(self) -> str:
        return type(self).__name__


class InputTakeover(TakeoverRule):
    """The person takes over by touching the controls (``person.input_active()``) and hands
    back by letting go for ``idle_seconds`` (of the backend's clock)."""

    def __init__(self, idle_seconds: float = 1.0):
        if not idle_seconds >= 0:
            raise ValueError(f"idle_seconds must be >= 0, got {idle_seconds!r}")
        self.idle_seconds = float(idle_seconds)
        self._idle_since: float | None = None

    def reset(self) -> None:
        self._idle_since = None

    def update(self, in_control, obs, person, person_out) -> bool:
        active = getattr(person, "input_active", None)
        if active is None:
            raise TypeError(f"InputTakeover needs a person driver with input_active() (pad, keyboard), "
                            f"got {type(person).__name__}")
        if active():
            self._idle_since = None
            return True
        if not in_control:
            return False
        t = obs.status.time
        if self._idle_since is None:
            self._idle_since = t
        return t - self._idle_since < self.idle_seconds - _EPS

    def describe(self) -> str:
        return f"input beyond the dead zone takes over; {self.idle_seconds:g} s without input hands back"


class ExpertTakeover(TakeoverRule):
    """The scripted expert as the person: takes over on a drift or a fast closing, hands back
    when centred and steady. Needs highway-env's ground truth (lateral offset, heading, gap).

    ``max_offset=1.0`` m: a 2 m wide car in a 4 m lane has its wheels on the marking there
    (notebook 01). ``min_ttc=2.5`` s to collision with the car ahead (gap / closing speed).
    """

    def __init__(self, max_offset: float = 1.0, min_ttc: float = 2.5, centred: float = 0.3,
                 max_heading: float = 0.02, steady_seconds: float = 1.0):
        for name, v in (("max_offset", max_offset), ("min_ttc", min_ttc), ("centred", centred),
                        ("max_heading", max_heading)):
            if not v > 0:
                raise ValueError(f"{name} must be positive, got {v!r}")
        if centred >= max_offset:
            raise ValueError(f"centred ({centred}) must be below max_offset ({max_offset}), or it never hands back")
        self.max_offset, self.min_ttc, self.centred = float(max_offset), float(min_ttc), float(centred)
        self.max_heading, self.steady_seconds = float(max_heading), float(steady_seconds)
        self._steady_since: float | None = None

    def reset(self) -> None:
        self._steady_since = None

    def time_to_collision(self, status) -> float:
        """Seconds until the car ahead is reached at the current closing speed (inf if not closing)."""
        if status.front_gap is None or status.front_speed is None:
            return float("inf")
        closing = status.speed - status.front_speed
        return status.front_gap / closing if closing > 0 else float("inf")

    def danger(self, status) -> bool:
        if status.lateral_offset is None:
            raise ValueError("ExpertTakeover needs the lane state of highway-env (lateral_offset is None)")
        return abs(status.lateral_offset) > self.max_offset or self.time_to_collision(status) < self.min_ttc

    def update(self, in_control, obs, person, person_out) -> bool:
        s = obs.status
        if not in_control:
            self._steady_since = None
            return self.danger(s)
        steady = (abs(s.lateral_offset) < self.centred and abs(s.heading_error or 0.0) < self.max_heading
                  and self.time_to_collision(s) >= self.min_ttc)
        if not steady:
            self._steady_since = None
            return True
        if self._steady_since is None:
            self._steady_since = s.time
        return s.time - self._steady_since < self.steady_seconds - _EPS

    def describe(self) -> str:
        return (f"takes over beyond {self.max_offset:g} m from the lane centre or under {self.min_ttc:g} s to "
                f"collision; hands back within {self.centred:g} m and {self.max_heading:g} rad for "
                f"{self.steady_seconds:g} s")


class SupervisedDriver(Driver):
    """The model drives; the person takes over when ``takeover_rule`` says so (see the module doc).

    Outputs are the model's while it drives and the person's, tagged ``"takeover"``, while the
    person does; the model is not asked while the person drives. :attr:`takeovers` counts the
    takeovers, :attr:`takeover_steps` the steps the person drove. The person quitting (Esc,
    the pad's quit button) ends the episode.
    """

    name = "supervised"

    def __init__(self, model_driver: Driver, person_driver: Driver, takeover_rule: TakeoverRule | None = None):
        self.model, self.person = model_driver, person_driver
        self.rule = takeover_rule or InputTakeover()
        self.kind = getattr(model_driver, "kind", model_driver.name)
        self.in_control = False
        self.takeovers = self.takeover_steps = 0

    def reset(self, seed: int | None = None, backend=None) -> None:
        self.model.reset(seed=seed, backend=backend)
        self.person.reset(seed=seed, backend=backend)
        self.rule.reset()
        self.in_control = False

    def act(self, obs: Observation) -> DriverOutput:
        person_out = self.person.act(obs)
        if person_out.stop:
            return person_out
        was = self.in_control
        self.in_control = self.rule.update(was, obs, self.person, person_out)
        if not self.in_control:
            return self.model.act(obs)
        self.takeovers += int(not was)
        self.takeover_steps += 1
        return DriverOutput(person_out.controls, strategy=TAKEOVER, label=person_out.label)

    def close(self) -> None:
        for d in (self.person, self.model):
            close = getattr(d, "close", None)
            if close is not None:
                close()
