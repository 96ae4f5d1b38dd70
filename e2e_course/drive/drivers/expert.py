"""The scripted expert: "programmable labels" from simulator state (notebook 01).

It drives like a careful human (smooth, rate-limited stick, a little noise) in segments of
the paper's three strategies, chosen so the recorded frames follow a target mix
(45/20/35 % by default):

* ``lane_center``: hold the lane centre at a cruising speed, following traffic (IDM).
* ``recovery``: let the car drift towards a lane marking until the wheels touch it, then
  steer back. With ``label_mode="corrective"`` (default) the frames of the drift are labelled
  with the steering that would bring the car back to the centre, which teaches recovery;
  ``"executed"`` records what was actually sent, as the paper's human did.
* ``braking``: close in on a slower vehicle ahead, then brake behind it (negative throttle).
"""
from __future__ import annotations

import math

import numpy as np

from ...controls import Controls
from ...errors import CourseError
from ...presets import DEFAULT_MIX
from ...sim.env import throttle_for_acceleration
from ...sim.scenarios import SIMULATION_HZ
from ..backends.base import Observation
from .base import Driver, DriverOutput

WHEELBASE = 5.0          # highway-env's kinematic car: heading rate ~ v * delta / length
LABEL_MODES = ("corrective", "executed")


def clamp(x: float, lo: float, hi: float) -> float:
    """``np.clip`` for one float, the same value at a tenth of the cost (the expert runs every step)."""
    return float(min(max(x, lo), hi))


class ExpertError(CourseError, ValueError):
    """A setting of the scripted expert outside its range."""


class MixError(ExpertError):
    """A strategy mix that does not parse or add up."""


def parse_mix(mix) -> dict[str, float]:
    """``"45,20,35"`` or a dict -> {strategy: percent}; percentages must be >= 0 and sum to 100."""
    names = list(DEFAULT_MIX)
    if isinstance(mix, str):
        try:
            values = [float(x) for x in mix.split(",")]
        except ValueError:
            raise MixError(f"mix {mix!r}: expected three numbers like 45,20,35 "
                           "(lane_center, recovery, braking)") from None
        if len(values) != 3:
            raise MixError(f"mix {mix!r}: expected three numbers (lane_center, recovery, braking)")
        mix = dict(zip(names, values))
    mix = {k: float(mix.get(k, 0.0)) for k in names} if mix else dict(DEFAULT_MIX)
    if any(v < 0 or not math.isfinite(v) for v in mix.values()):
        raise MixError(f"mix {mix}: percentages must be finite and >= 0")
    if abs(sum(mix.values()) - 100.0) > 1e-6:
        raise MixError(f"mix {mix}: percentages sum to {sum(mix.values()):g}, expected 100")
    return mix


class ExpertDriver(Driver):
    """Scripted driver for the highway backend; needs the ground-truth fields of DrivingStatus."""

    name = "expert"

    def __init__(self, mix=None, label_mode: str = "corrective", cruise_speed=(23.0, 27.0),
                 steer_rate: float = 45.0, noise: float = 1.0, seed: int | None = None,
                 steering_range: float = 0.05):
        if label_mode not in LABEL_MODES:
            raise ExpertError(f"label_mode must be one of {', '.join(LABEL_MODES)}, got {label_mode!r}")
        self.mix = parse_mix(mix)
        self.label_mode = label_mode
        self.cruise_range = cruise_speed
        self.steer_rate = steer_rate          # stick units per second
        self.noise_sigma = noise              # stick units, Ornstein-Uhlenbeck
        self.steering_range = steering_range
        self.rng = np.random.default_rng(seed)
        self.frames = {k: 0 for k in self.mix}
        self.backend = None
        self.hz = float(SIMULATION_HZ)        # steps per simulated s: the backend's, once reset with one
        self._new_episode()

    # -- episode and segment bookkeeping -----------------------------------------------------
    def reset(self, seed=None, backend=None) -> None:
        self.backend = backend
        self.hz = float(getattr(backend, "fps", None) or SIMULATION_HZ)
        if seed is not None:
            self.rng = np.random.default_rng([seed, 7])
        self._new_episode()

    def _new_episode(self):
        self.steer = 0.0
        self.throttle = 20.0
        self.noise = 0.0
        self.strategy, self.phase, self.until = "lane_center", "", 2.0     # settle for 2 s first
        self.cruise = float(self.rng.uniform(*self.cruise_range))

    def _next_segment(self, t: float, status):
        total = sum(self.frames.values()) + 1
        deficit = np.array([max(self.mix[k] / 100 * total - self.frames[k], 0.0) + 1e-3 * self.mix[k]
                            for k in self.mix])
        weights = deficit ** 2
        self.strategy = str(self.rng.choice(list(self.mix), p=weights / weights.sum()))
        self.cruise = float(self.rng.uniform(*self.cruise_range))
        if self.strategy == "lane_center":
            self.phase, self.until = "", t + self.rng.uniform(4, 9)
        elif self.strategy == "recovery":
            self.phase, self.until = "drift", t + 8.0
            self.drift_sign = float(self.rng.choice([-1.0, 1.0]))
            self.drift_bias = float(self.rng.uniform(3.0, 6.0))
            self.drift_limit = float(self.rng.uniform(0.9, 1.3))     # wheels on the marking
        else:
            self.phase, self.until = "close", t + 12.0
            self._ensure_target(status)

    def _ensure_target(self, status) -> None:
        """Braking needs a slower car ahead; ask the backend for one if none is near."""
        gap, closing = status.front_gap, status.speed - (status.front_speed or status.speed)
        if gap is not None and ((gap < 60 and closing > 2) or (gap < 100 and closing > 4)):
            return                     # a slower car is already ahead: brake behind that one
        if hasattr(self.backend, "spawn_vehicle_ahead"):
            for distance in self.rng.uniform(55, 90, size=4):
                slower = max(status.speed - self.rng.uniform(8, 12), 14.0)    # no stop-and-go jams
                if self.backend.spawn_vehicle_ahead(distance, slower):
                    return

    # -- control laws ----------------------------------------------------------------------------
    def lateral_law(self, status, target_offset: float = 0.0) -> float:
        """Stick units that steer towards ``target_offset`` from the lane centre."""
        v = max(status.speed, 5.0)
        error = status.lateral_offset - target_offset
        heading_wanted = math.asin(clamp(-0.5 * error / v, -0.2, 0.2))
        rate = 2.0 * (heading_wanted - status.heading_error) + v * (status.curvature or 0.0)
        delta = WHEELBASE * rate / v
        return clamp(delta / self.steering_range * 100.0, -100, 100)

    def longitudinal_law(self, status, speed_wanted: float, headway: float | None, min_gap: float = 6.0) -> float:
        """IDM acceleration towards ``speed_wanted`` keeping ``headway`` s behind the car ahead
        (``headway=None`` ignores the car ahead: the closing phase of ``braking``)."""
        v, a_max, b = status.speed, 1.5, 3.0
        acc = a_max * (1 - (v / speed_wanted) ** 4)
        if status.front_gap is not None and headway is not None:
            dv = v - (status.front_speed or 0.0)
            s_star = min_gap + max(v * headway + v * dv / (2 * math.sqrt(a_max * b)), 0.0)
            acc -= a_max * (s_star / max(status.front_gap, 0.5)) ** 2
        return clamp(acc, -6.0, a_max)

    def act(self, obs: Observation) -> DriverOutput:
        s = obs.status
        if s.lateral_offset is None:
            raise ExpertError("the expert drives from ground-truth lane state: give it a highway-env backend, not a screen")
        t = s.time
        if self.strategy == "recovery" and self.phase == "drift" and t >= self.until:
            self.phase, self.until = "recover", t + 5.0       # a drift that ran out of time still recovers
        elif t >= self.until or (self.strategy == "recovery" and self.phase == "done"):
            self._next_segment(t, s)

        corrective = self.lateral_law(s, 0.0)
        wanted_steer, label_steer = corrective, None
        speed_wanted, headway = self.cruise, 1.4
        if self.strategy == "recovery":
            if self.phase == "drift":      # drift out to just past the marking, at any speed
                road = WHEELBASE * (s.curvature or 0.0) / self.steering_range * 100.0   # what the curve needs
                outward = self.lateral_law(s, self.drift_sign * (self.drift_limit + 0.6)) - road
                wanted_steer = road + clamp(outward, -self.drift_bias, self.drift_bias)
                label_steer = corrective
                if abs(s.lateral_offset) >= self.drift_limit or t >= self.until:
                    self.phase, self.until = "recover", t + 5.0
            elif self.phase == "recover" and abs(s.lateral_offset) < 0.15 and abs(s.heading_error) < 0.01:
                self.phase = "done"
        elif self.strategy == "braking":
            if self.phase == "close":      # drive up to it, ignoring it until the braking point
                speed_wanted, headway = self.cruise + 4.0, None
                if int(t * self.hz) % round(self.hz) == 0:      # once per simulated second
                    self._ensure_target(s)
                closing = s.speed - (s.front_speed if s.front_speed is not None else s.speed)
                if s.front_gap is not None and s.front_gap < max(12.0, 0.8 * s.speed) + max(closing, 0) ** 2 / 8:
                    self.phase, self.until = "brake", t + 6.0
            else:
                speed_wanted, headway = min(self.cruise, (s.front_speed or self.cruise)) - 2.0, 1.8
                if s.front_speed is None or s.speed <= s.front_speed + 0.3:
                    self.until = min(self.until, t + 0.5)       # matched its speed: segment over

        dt = 1.0 / self.hz
        max_step = self.steer_rate * dt
        self.noise += -self.noise * dt + self.noise_sigma * math.sqrt(2 * dt) * self.rng.standard_normal()
        self.steer += clamp(wanted_steer - self.steer, -max_step, max_step)
        steer = clamp(self.steer + self.noise, -100, 100)
        acc = self.longitudinal_law(s, speed_wanted, headway)
        throttle_wanted = throttle_for_acceleration(acc, s.speed)
        up, down = 90.0 * dt, 240.0 * dt       # the brake is pressed faster than the throttle
        self.throttle += clamp(throttle_wanted - self.throttle, -down, up)
        controls = Controls.clipped(steer, self.throttle)
        label = None
        if label_steer is not None and self.label_mode == "corrective":
            label = Controls.clipped(label_steer + self.noise, self.throttle)
        self.frames[self.strategy] = self.frames.get(self.strategy, 0) + 1
        return DriverOutput(controls, strategy=self.strategy, label=label)
