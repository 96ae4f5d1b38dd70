"""Checks for the exercises of notebook 00 (the framework, the presets, the registered env).

Each ``check_*`` function takes the learner's answer, prints whether it is right (with a hint
when it is not) and returns True or False; none raises on a wrong or missing answer, so a
notebook runs from top to bottom before any exercise is done. The checks that need the
simulator drive it themselves with frames off (a few CPU seconds).
"""
from __future__ import annotations

import math

from .answers import correct, integer, not_yet, number

CONSTANT_LIMIT_S = 60.0          # exercise 3 drives at most this long


def _env():
    import gymnasium as gym

    import e2e_course  # noqa: F401  (registers the env)

    from ..sim.env import ENV_ID
    return gym.make(ENV_ID, frames=False)


def start_lanes(seeds) -> dict[int, int]:
    """The lane the car starts in for each seed of the registered env (its default scenario)."""
    env = _env()
    try:
        return {int(s): int(env.reset(seed=int(s))[1]["status"]["lane_index"]) for s in seeds}
    finally:
        env.close()


def check_start_lanes(lanes, seeds=range(1, 7)) -> bool:
    """Exercise 1: the start lane (0 = leftmost) of ``gymnasium.make("e2e_course/Highway-v0")``
    after ``reset(seed=s)`` for each seed in ``seeds`` (default 1..6: seed 0's lane is in the
    notebook's first frame); ``lanes`` is a list in the seeds' order or a dict seed -> lane."""
    seeds = [int(s) for s in seeds]
    if isinstance(lanes, dict):
        given = {int(k): v for k, v in lanes.items()}
    elif isinstance(lanes, (list, tuple)) and len(lanes) == len(seeds):
        given = dict(zip(seeds, lanes))
    else:
        return not_yet(f"give {len(seeds)} lane numbers, one per seed {seeds}, as a list in that order; "
                       "read info['status']['lane_index'] after env.reset(seed=s)")
    if set(given) != set(seeds) or any(integer(v) is None for v in given.values()):
        return not_yet(f"give one whole lane number for each of the seeds {seeds}")
    truth = start_lanes(seeds)
    wrong = [s for s in seeds if integer(given[s]) != truth[s]]
    if not wrong:
        counts = {k: list(truth.values()).count(k) for k in sorted(set(truth.values()))}
        return correct(f"start lanes {[truth[s] for s in seeds]} (lane: starts {counts}); a few seeds are "
                       "lopsided, which is why collect cycles the start lane episode by episode")
    if all(integer(given[s]) == 3 - truth[s] for s in seeds):
        return not_yet("lane 0 is the leftmost lane: lane_index counts from the left (+ lateral = right)")
    return not_yet(f"{len(wrong)} of the {len(seeds)} seeds start elsewhere: reset each seed and print "
                   "info['status']['lane_index']")


def steady_speed(throttle: float) -> float:
    """The speed (m/s) at which the course's pedal law balances drag for a constant ``throttle``."""
    from ..sim.env import DRAG, ENGINE_ACC, SIM_CONFIG
    top = SIM_CONFIG["action"]["speed_range"][1]
    if throttle <= 0:
        return 0.0
    return min(math.sqrt(ENGINE_ACC * throttle / 60.0 / DRAG), top)


def check_steady_speeds(speed_at_23, speed_at_60) -> bool:
    """Exercise 2: the speed (m/s) a steady throttle of 23 and of 60 settles to."""
    from ..sim.env import DRAG, ENGINE_ACC
    a, b = number(speed_at_23), number(speed_at_60)
    if a is None or b is None:
        return not_yet("give two speeds in m/s; solve pedal_acceleration(throttle, v) = 0 for v "
                       "(e2e_course/sim/env.py)")
    want_a, want_b = steady_speed(23.0), steady_speed(60.0)
    if abs(a - want_a) <= 0.5 and abs(b - want_b) <= 0.5:
        return correct(f"{want_a:.1f} m/s and {want_b:.0f} m/s: {ENGINE_ACC:g} m/s^2 x t/60 = {DRAG:g} v^2, and "
                       "at full throttle the simulator's speed range caps it")
    if abs(a - want_a ** 2) < 5 or abs(b - want_b ** 2) < 5:
        return not_yet("that is v squared: take the square root")
    if abs(a - want_a) > 0.5:
        return not_yet("at a steady speed pedal_acceleration(throttle, v) is zero: the engine term equals the "
                       "drag term (ENGINE_ACC and DRAG in e2e_course/sim/env.py)")
    return not_yet("the speed for 23 is right; for 60 solve the same balance, then look at the simulator's "
                   "speed range (SIM_CONFIG in e2e_course/sim/env.py)")


def constant_failure_time(seed: int, limit_s: float = CONSTANT_LIMIT_S):
    """(seconds, failure kind) until the constant driver (steering 0, throttle 23) fails on the
    registered env's default scenario from ``seed``, or (None, None) if it lasts ``limit_s``."""
    import numpy as np

    from ..presets import CONSTANT_THROTTLE
    env = _env()
    try:
        env.reset(seed=int(seed))
        action = np.array([0.0, CONSTANT_THROTTLE / 60.0], np.float32)
        fps = env.unwrapped.fps
        for step in range(1, round(limit_s * fps) + 1):
            _, _, terminated, truncated, info = env.step(action)
            if terminated:
                return step / fps, info["status"]["failure_kind"]
            if truncated:
                break
        return None, None
    finally:
        env.close()


def check_constant_failure(times, shown_seed: int = 0) -> bool:
    """Exercise 3: ``{seed: seconds}`` until the constant driver (steering 0, throttle 23) fails,
    for one to five seeds of your choice other than ``shown_seed`` (the notebook drives that one),
    ``None`` if it lasts 60 s; tolerance 0.2 s."""
    if not isinstance(times, dict) or not 1 <= len(times) <= 5 or any(integer(s) is None for s in times):
        return not_yet("give a dict {seed: seconds} for one to five whole-number seeds")
    if any(integer(s) == shown_seed for s in times):
        return not_yet(f"seed {shown_seed} is the one the notebook drives: choose other seeds")
    wrong = []
    for seed, t in times.items():
        want, _ = constant_failure_time(int(seed))
        got = None if t is None else number(t)
        if (want is None) != (got is None) or (want is not None and abs(got - want) > 0.2):
            wrong.append(seed)
    if wrong:
        return not_yet(f"seed(s) {wrong}: drive env.step([0, 23/60]) until terminated is True and count "
                       "steps / fps (env.unwrapped.fps steps per simulated second)")
    return correct("no skill lasts seconds on the curved course: every trained model in notebook 04 "
                   "has to beat that")
