"""The one closed loop: backend + driver + observers (notebook 01 records with it,
notebook 04 evaluates with it, notebook 05 drives GTA V with it).

Each step the driver sees an observation, decides, the backend executes, and every
observer is told ``(obs, decision, next_obs)``. Recording, metrics, progress bars and
video are observers; nothing else differs between collecting data and testing a model.
One episode's stepping is an :class:`EpisodeRun`: :func:`run_episode` drives one, and
:func:`~e2e_course.drive.lockstep.run_lockstep` drives several side by side with one batched
decision per step (the benchmark and ``evaluate``).

The episode's summary owns the course's one failure rule: a failure is a collision, a lane
departure, a driver failure or a person taking over, and NVIDIA's autonomy charges each
6 s (:func:`autonomy_percent`). The metrics, their aggregate and the statistics all count
with it (notebooks 04 and 05).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import CourseError
from ..presets import INTERVENTION_COST_S
from .backends.base import Backend, Observation
from .drivers.base import Driver, DriverOutput

FAILURE_POLICIES = ("stop", "reset", "ignore")
class LoopError(CourseError, ValueError):
    """An episode rule outside what the loop knows."""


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

    def should_stop(self) -> bool:
        """Polled before every step: True ends the episode (``ended_by == "observer"``), e.g. a
        recorder that holds enough frames."""
        return False

    def lane(self) -> Observer:
        """An observer like this one for another episode driven at the same time
        (:mod:`~e2e_course.drive.lockstep`). Observers that keep per-episode state override it."""
        raise TypeError(f"{type(self).__name__} watches one episode at a time; drive with batch 1")


class StopWhen(Observer):
    """An observer that ends the episode as soon as ``condition()`` is true."""

    def __init__(self, condition):
        self.condition = condition

    def should_stop(self) -> bool:
        return bool(self.condition())


@dataclass(frozen=True)
class EpisodeRules:
    """What bounds an episode and what a failure does (see :func:`run_episode`)."""

    duration: float | None = None      # simulated s
    max_steps: int | None = None
    on_failure: str = "stop"

    def __post_init__(self):
        if self.on_failure not in FAILURE_POLICIES:
            raise LoopError(f"on_failure must be one of {', '.join(FAILURE_POLICIES)}, got {self.on_failure!r}")


class EpisodeRun:
    """One episode's stepping: :meth:`start`, then :meth:`advance` with the driver's decision on
    :attr:`observation` until it returns ``True``; :attr:`summary` holds the result.

    :func:`run_episode` drives one of these; :func:`~e2e_course.drive.lockstep.run_lockstep`
    drives several side by side, so both loops are this one. ``wall_seconds`` counts the time
    spent on this episode: its decisions (``driver_ms``) and its steps.
    """

    def __init__(self, backend: Backend, driver: Driver, observers=(), seed: int | None = None, episode: int = 0,
                 rules: EpisodeRules = EpisodeRules()):
        self.backend, self.driver, self.observers = backend, driver, list(observers)
        self.rules = rules
        # duck-typed observers (no Observer base) may leave should_stop out
        self._stops = [o.should_stop for o in self.observers if hasattr(o, "should_stop")]
        self.summary = EpisodeSummary(episode=episode, seed=seed)
        self.observation: Observation | None = None
        self.done = self._started = self._finished = False

    def start(self) -> bool:
        """Reset the driver and the backend, tell the observers; returns :attr:`done`."""
        self.driver.reset(seed=self.summary.seed, backend=self.backend)
        self.observation = self.backend.reset(seed=self.summary.seed)
        for o in self.observers:
            o.episode_start(self.summary, self.observation)
        self._started = True
        return self._check_limits()

    def advance(self, decision: DriverOutput, driver_ms: float) -> bool:
        """Execute ``decision`` (taken in ``driver_ms``); returns whether the episode has ended."""
        t0 = time.perf_counter()
        try:
            self.summary.driver_ms.append(driver_ms)
            if not self._step(decision):
                self._check_limits()
        finally:
            self.summary.wall_seconds += time.perf_counter() - t0 + driver_ms / 1000.0
        if self.done:
            self.finish()
        return self.done

    def finish(self) -> EpisodeSummary:
        """End the episode (once): the observers' ``episode_end``. Also after an error."""
        self.done = True
        if self._started and not self._finished:
            self._finished = True
            for o in self.observers:
                o.episode_end(self.summary)
        return self.summary

    def _check_limits(self) -> bool:
        summary, rules = self.summary, self.rules
        if rules.max_steps is not None and summary.steps >= rules.max_steps:
            self.done = True
        elif rules.duration is not None and self.observation.status.time >= rules.duration - 1e-9:
            self.done = True
        elif any(stop() for stop in self._stops):
            summary.ended_by, self.done = "observer", True
        return self.done

    def _step(self, decision: DriverOutput) -> bool:
        """One step of the car; True if it ended the episode."""
        summary, backend, obs = self.summary, self.backend, self.observation
        if decision.stop:
            backend.step(decision.controls)        # the last command (brake, neutral) still reaches the car
            summary.ended_by = "driver"
            if decision.failure:
                summary.driver_failures += 1
                summary.failure_times.append(obs.status.time)
                summary.failure_kinds.append("driver")
                summary.ended_by = "driver_failure"
            self.done = True
            return True
        next_obs = backend.step(decision.controls)
        summary.steps += 1
        for o in self.observers:
            o.step(obs, decision, next_obs)
        status = next_obs.status
        summary.time, summary.distance = status.time, status.distance
        failed = self._record_failure(status)
        self.observation = next_obs
        if next_obs.done:
            summary.ended_by, self.done = "backend", True
        elif failed and self.rules.on_failure == "stop":
            summary.ended_by, self.done = "failure", True
        elif failed and self.rules.on_failure == "reset" and not status.intervention:   # a person already took over
            self.observation = backend.intervene()
        return self.done

    def _record_failure(self, status) -> bool:
        summary = self.summary
        failed = status.collided or status.out_of_lane or status.intervention
        if failed:
            summary.collisions += int(status.collided)
            summary.lane_departures += int(status.out_of_lane and not status.collided)
            summary.interventions += int(status.intervention and not (status.collided or status.out_of_lane))
            summary.failure_times.append(status.time)
            summary.failure_kinds.append(status.failure_kind or ("intervention" if status.intervention
                                                                 else "failure"))
        return bool(failed)


def run_episode(backend: Backend, driver: Driver, observers=(), seed: int | None = None,
                episode: int = 0, duration: float | None = None, max_steps: int | None = None,
                on_failure: str = "stop") -> EpisodeSummary:
    """Drive one episode and return its summary.

    ``duration`` (simulated s) and ``max_steps`` bound it; ``on_failure`` says what a
    collision or complete lane departure does: ``stop`` the episode (time to first
    failure), ``reset`` the car to its lane centre and go on (an intervention, for the
    autonomy metric), or ``ignore`` it. An observer ends it early when its ``should_stop()``
    says so (:class:`StopWhen`: e.g. a recorder that has enough frames).
    """
    run = EpisodeRun(backend, driver, observers, seed, episode, EpisodeRules(duration, max_steps, on_failure))
    try:
        done = run.start()
        while not done:
            t0 = time.perf_counter()
            decision = driver.act(run.observation)
            done = run.advance(decision, (time.perf_counter() - t0) * 1000.0)
    finally:
        run.finish()
    return run.summary
