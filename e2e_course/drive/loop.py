"""The one closed loop: backend + driver + observers (notebook 01 records with it,
notebook 04 evaluates with it, notebook 05 drives GTA V with it).

Each step the driver sees an observation, decides, the backend executes, and every
observer is told ``(obs, decision, next_obs)``. Recording, metrics, progress bars and
video are observers; nothing else differs between collecting data and testing a model.

The episode's summary owns the course's one failure rule: a failure is a collision, a lane
departure, a driver failure or a person taking over, and NVIDIA's autonomy charges each
6 s (:func:`autonomy_percent`). The metrics, their aggregate and the statistics all count
with it (notebooks 04 and 05).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..presets import INTERVENTION_COST_S
from .backends.base import Backend, Observation
from .drivers.base import Driver, DriverOutput

FAILURE_POLICIES = ("stop", "reset", "ignore")
FAILURE_COUNTS = ("collisions", "lane_departures", "driver_failures", "interventions")   # each is a failure


def autonomy_percent(failures, elapsed_s):
    """NVIDIA's autonomy, ``(1 - failures * 6 s / elapsed) * 100``, floored at 0 (and 0 when nothing
    was driven); for numbers, or element-wise for arrays (the statistics resample with it)."""
    f, e = np.asarray(failures, float), np.asarray(elapsed_s, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(e > 0, np.maximum((1.0 - f * INTERVENTION_COST_S / e) * 100.0, 0.0), 0.0)
    return float(a) if a.ndim == 0 else a


@dataclass
class EpisodeSummary:
    episode: int
    seed: int | None
    steps: int = 0
    time: float = 0.0                  # simulated s
    distance: float = 0.0              # m
    collisions: int = 0
    lane_departures: int = 0
    driver_failures: int = 0           # e.g. a model that output NaN (it braked and stopped)
    interventions: int = 0             # a person took over (GTA V, where nothing else is known)
    failure_times: list = field(default_factory=list)   # simulated s of each failure
    failure_kinds: list = field(default_factory=list)   # rear-end, side collision, left edge, ... of each
    ended_by: str = "duration"         # duration | failure | backend | driver | driver_failure | observer
    wall_seconds: float = 0.0
    driver_ms: list = field(default_factory=list)       # per-step decision latency

    @property
    def failures(self) -> int:
        """Every failure of the episode, takeovers included (:data:`FAILURE_COUNTS`)."""
        return sum(getattr(self, k) for k in FAILURE_COUNTS)

    @property
    def autonomy_percent(self) -> float:
        return autonomy_percent(self.failures, self.time)

    @property
    def fps(self) -> float:
        return self.steps / self.wall_seconds if self.wall_seconds > 0 else 0.0


class Observer:
    """Hooks called by :func:`run_episode`; override the ones you need."""

    def episode_start(self, summary: EpisodeSummary, obs: Observation) -> None: ...

    def step(self, obs: Observation, decision: DriverOutput, next_obs: Observation) -> None: ...

    def episode_end(self, summary: EpisodeSummary) -> None: ...

    def close(self) -> None: ...


def run_episode(backend: Backend, driver: Driver, observers=(), seed: int | None = None,
                episode: int = 0, duration: float | None = None, max_steps: int | None = None,
                on_failure: str = "stop", should_stop=None) -> EpisodeSummary:
    """Drive one episode and return its summary.

    ``duration`` (simulated s) and ``max_steps`` bound it; ``on_failure`` says what a
    collision or complete lane departure does: ``stop`` the episode (time to first
    failure), ``reset`` the car to its lane centre and go on (an intervention, for the
    autonomy metric), or ``ignore`` it. ``should_stop()`` is polled each step (e.g. a
    recorder that has enough frames).
    """
    if on_failure not in FAILURE_POLICIES:
        raise ValueError(f"on_failure must be one of {FAILURE_POLICIES}, got {on_failure!r}")
    summary = EpisodeSummary(episode=episode, seed=seed)
    driver.reset(seed=seed, backend=backend)
    obs = backend.reset(seed=seed)
    for o in observers:
        o.episode_start(summary, obs)
    start = time.perf_counter()
    try:
        while True:
            if max_steps is not None and summary.steps >= max_steps:
                break
            if duration is not None and obs.status.time >= duration - 1e-9:
                break
            if should_stop is not None and should_stop():
                summary.ended_by = "observer"
                break
            t0 = time.perf_counter()
            decision = driver.act(obs)
            summary.driver_ms.append((time.perf_counter() - t0) * 1000.0)
            if decision.stop:
                backend.step(decision.controls)        # the last command (brake, neutral) still reaches the car
                summary.ended_by = "driver"
                if decision.failure:
                    summary.driver_failures += 1
                    summary.failure_times.append(obs.status.time)
                    summary.failure_kinds.append("driver")
                    summary.ended_by = "driver_failure"
                break
            next_obs = backend.step(decision.controls)
            summary.steps += 1
            for o in observers:
                o.step(obs, decision, next_obs)
            status = next_obs.status
            summary.time, summary.distance = status.time, status.distance
            failed = status.collided or status.out_of_lane or status.intervention
            if failed:
                summary.collisions += int(status.collided)
                summary.lane_departures += int(status.out_of_lane and not status.collided)
                summary.interventions += int(status.intervention and not (status.collided or status.out_of_lane))
                summary.failure_times.append(status.time)
                summary.failure_kinds.append(status.failure_kind or ("intervention" if status.intervention
                                                                     else "failure"))
            obs = next_obs
            if next_obs.done:
                summary.ended_by = "backend"
                break
            if failed and on_failure == "stop":
                summary.ended_by = "failure"
                break
            if failed and on_failure == "reset" and not status.intervention:   # a person already took over
                obs = backend.intervene()
    finally:
        summary.wall_seconds = time.perf_counter() - start
        for o in observers:
            o.episode_end(summary)
    return summary
