"""Episodes in lockstep: one worker drives K episodes side by side and decides for all K with one
call, a model's one batched forward (notebook 04; the benchmark and ``evaluate`` use it).

Each of the K lanes is an :class:`~e2e_course.drive.loop.EpisodeRun` on its own backend (its own
simulator), so an episode is stepped exactly as :func:`~e2e_course.drive.loop.run_episode` steps
it; a lane whose episode ends takes the next seed until the seeds are done. A driver that keeps
state from step to step (``shares_episodes = False``) gets a copy per lane.
"""
from __future__ import annotations

import copy
import time

import numpy as np

from ..errors import CourseError
from ..presets import LOCKSTEP_MAX_BATCH, LOCKSTEP_MIN_GAIN
from .backends.base import DrivingStatus, Observation
from .drivers.base import Driver
from .loop import EpisodeRules, EpisodeRun

BATCH_SIZES = (1, 2, 4, 8, 16, 32)


class BatchError(CourseError, ValueError):
    """A batch size or worker count below 1."""


def check_count(value, option: str):
    """``value`` if it is None (automatic) or an integer >= 1, else a one-line error naming ``option``."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
        raise BatchError(f"{option} must be a whole number >= 1, got {value!r}")
    return value


def has_batched_decisions(driver: Driver) -> bool:
    """Whether ``driver`` decides for several episodes at once (its own ``act_batch``), which is
    what makes driving them side by side faster."""
    return driver.shares_episodes and type(driver).act_batch is not Driver.act_batch


def auto_batch(driver: Driver, frame_shape, episodes: int, limit: int = LOCKSTEP_MAX_BATCH) -> int:
    """How many episodes to drive side by side: the smallest K of 1, 2, 4, 8 after which the next size
    no longer cuts the measured decision time per frame by more than ``LOCKSTEP_MIN_GAIN`` (10 %),
    capped at ``limit`` (8) and at ``episodes`` (the cap itself is the last size tried); 1 for a
    driver without batched decisions."""
    cap = max(1, min(limit, episodes))
    if not has_batched_decisions(driver) or cap == 1:
        return 1
    blank = Observation(np.zeros(tuple(frame_shape), np.uint8), DrivingStatus())
    best, best_ms = 1, per_frame_ms(driver, blank, 1)
    for k in [k for k in BATCH_SIZES[1:] if k < cap] + [cap]:
        ms = per_frame_ms(driver, blank, k)
        if ms > best_ms * (1 - LOCKSTEP_MIN_GAIN):
            break
        best, best_ms = k, ms
    return best


def per_frame_ms(driver: Driver, obs: Observation, k: int, repeats: int = 3) -> float:
    """The fastest of ``repeats`` batched decisions on ``k`` copies of ``obs``, per frame (one warm-up)."""
    batch = [obs] * k
    driver.act_batch(batch)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        driver.act_batch(batch)
        times.append(time.perf_counter() - t0)
    return min(times) * 1000.0 / k


def run_lockstep(backends: list, driver: Driver, seeds: list, rules: EpisodeRules = EpisodeRules(),
                 observers=(), on_end=None) -> list:
    """Drive one episode per seed, ``len(backends)`` at a time; returns their summaries in seed order.

    ``observers`` watch the first lane; the others get ``o.lane()`` of each. ``on_end(run)`` is
    called with each :class:`~e2e_course.drive.loop.EpisodeRun` as it ends, before its lane takes
    the next seed. Each step's decision time is shared out equally over the episodes it served.
    """
    lanes = min(len(backends), len(seeds))
    drivers = [driver] * lanes if driver.shares_episodes or lanes == 1 else \
        [lane_copy(driver, backends) for _ in range(lanes)]
    lane_observers = [list(observers)] + [[o.lane() for o in observers] for _ in range(1, lanes)]
    queue = iter(enumerate(seeds))
    summaries = [None] * len(seeds)
    active: dict[int, EpisodeRun] = {}

    def refill(lane: int) -> None:
        for episode, seed in queue:
            run = EpisodeRun(backends[lane], drivers[lane], lane_observers[lane], seed, episode, rules)
            active[lane] = run
            if not run.start():
                return
            ended(lane)
        active.pop(lane, None)

    def ended(lane: int) -> None:
        run = active[lane]
        summaries[run.summary.episode] = run.finish()
        if on_end is not None:
            on_end(run)

    try:
        for lane in range(lanes):
            refill(lane)
        while active:
            for lane, decision, ms in decide(active, drivers):
                if active[lane].advance(decision, ms):
                    ended(lane)
                    refill(lane)
    finally:
        for run in active.values():
            run.finish()
    return summaries


def lane_copy(driver: Driver, backends: list) -> Driver:
    """An independent copy of ``driver`` for one lane; backends it holds from earlier episodes are
    not copied (``reset`` hands it its lane's)."""
    memo = {id(b): b for b in backends}
    partner = driver.batch_partner()
    if partner is not None:                 # shared by every lane: its one batched decision serves them all
        memo[id(partner)] = partner
    held = getattr(driver, "backend", None)
    if held is not None:
        memo[id(held)] = None
    return copy.deepcopy(driver, memo)


def decide(active: dict, drivers: list) -> list:
    """(lane, decision, ms) for every active lane: one ``act_batch`` call per distinct driver, or per
    distinct :meth:`~e2e_course.drive.drivers.base.Driver.batch_partner` (then each lane's driver
    decides after it)."""
    groups: dict[int, list] = {}
    for lane in active:
        groups.setdefault(id(drivers[lane].batch_partner() or drivers[lane]), []).append(lane)
    decisions = []
    for lanes in groups.values():
        t0 = time.perf_counter()
        observations = [active[lane].observation for lane in lanes]
        partner = drivers[lanes[0]].batch_partner()
        if partner is None:
            outs = drivers[lanes[0]].act_batch(observations)
        else:
            outs = [drivers[lane].act_after(o, first) for lane, o, first in
                    zip(lanes, observations, partner.act_batch(observations))]
        ms = (time.perf_counter() - t0) * 1000.0 / len(lanes)
        decisions += [(lane, out, ms) for lane, out in zip(lanes, outs)]
    return decisions
