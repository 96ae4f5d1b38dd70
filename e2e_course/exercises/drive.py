"""Checks for the exercises of notebook 04 (the closed loop, the benchmark, DAgger).

Each ``check_*`` function takes the learner's answer, prints whether it is right (with a hint
when it is not) and returns True or False; none raises on a wrong or missing answer (or on
results that are not there yet), so a notebook runs from top to bottom before any exercise is
done. Where the right answer depends on the learner's own results, the check computes it from
the run folder (``runs/<preset>/`` unless told otherwise).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from .answers import correct, not_yet, number, pair

PREDICTION = (0.8, -0.8)       # exercise 1: the normalised prediction (steering, throttle)


def check_gain_and_cap(course, other, prediction=PREDICTION) -> bool:
    """Exercise 1: what the course sends for ``prediction`` (steering gain 1.5, throttle at most 36
    of 60 with braking uncapped), and what the other reading (braking capped at -36 too) sends,
    each as (steering, throttle) in paper units."""
    from ..controls import Controls
    from ..presets import STEERING_GAIN, THROTTLE_CAP
    c, o = pair(course), pair(other)
    if c is None or o is None:
        return not_yet("give two pairs in paper units, e.g. check_gain_and_cap(course=(75, 36), "
                                  "other=(75, 36)); ModelDriver.controls_from_prediction does the course's")
    s, t = prediction
    cap = THROTTLE_CAP * 60
    want_c = Controls.clipped(s * 100 * STEERING_GAIN, min(t * 60, cap))
    want_c = (want_c.steering, want_c.throttle)
    want_o = (want_c[0], min(max(t * 60, -cap), cap))

    def close(a, b):
        return all(abs(x - y) < 0.05 for x, y in zip(a, b))

    if close(c, want_c) and close(o, want_o):
        return correct(f"course {want_c[0]:+g}, {want_c[1]:+g}; other reading {want_o[0]:+g}, {want_o[1]:+g}: "
                             "the gain pushes steering past full lock (clipped at 100); only the other reading "
                             "touches the brake")
    if abs(c[0] - s * 100 * STEERING_GAIN) < 0.05:
        return not_yet(f"{c[0]:g} is beyond full lock: the steering is clipped to -100..100")
    if abs(c[0] - s * 100) < 0.05:
        return not_yet(f"the steering gain is {STEERING_GAIN:g}: multiply before clipping")
    if not close(c, want_c):
        if abs(c[1] - max(t * 60, -cap)) < 0.05 and t * 60 < -cap:
            return not_yet("that is the other reading's brake; the course never caps braking")
        return not_yet("the course's throttle is prediction x 60, at most 36; a brake passes unchanged")
    return not_yet("the course's pair is right; the other reading caps braking at -36 as well")


def _eval_result(run, level: str, name: str):
    path = Path(run) / "eval" / level / f"{name}.json"
    if not path.is_file():
        return None, path
    try:
        return json.loads(path.read_text()), path
    except json.JSONDecodeError:
        return None, path


def check_gain_prediction(prediction, difference, a: str = "pilotnet", b: str = "pilotnet-gain1",
                          level: str = "cruise", run=None, preset=None) -> bool:
    """Exercise 2 (predict, then measure): ``prediction``, the autonomy (%) you expected of driver
    ``b`` (PilotNet at steering gain 1.0) on ``level`` before driving it; ``difference``, the paired
    autonomy difference ``b - a`` on the same seeds that you read from ``compare_runs``. Both runs
    are read from ``eval/<level>/<driver>.json`` of the run folder (``run_suite`` writes them)."""
    from ..evaluation.stats import StatsError, compare_runs, summarise
    metric = "autonomy_percent"
    if run is None:
        from ..notebook import course_root
        from ..presets import get_preset
        run = course_root() / "runs" / get_preset(preset).name
    ra, pa = _eval_result(run, level, a)
    rb, pb = _eval_result(run, level, b)
    missing = [p.name for r, p in ((ra, pa), (rb, pb)) if r is None]
    if missing:
        return not_yet(f"no result for {', '.join(missing)} on {level} yet: drive them with run_suite "
                       "into the run folder first")
    p, d_given = number(prediction), number(difference)
    if p is None or not 0 <= p <= 100 or d_given is None:
        return not_yet("give your prediction (an autonomy in %, 0..100, written before driving) and the paired "
                       "difference you measured (a number, gain 1.0 minus gain 1.5)")
    try:
        c = compare_runs(ra, rb, metric=metric, name_a=a, name_b=b)
    except StatsError as exc:
        return not_yet(f"these two runs cannot be compared paired: {exc}")
    d = c.differences[metric]
    if abs(d_given - d.difference.estimate) > 0.05 + 1e-9:
        return not_yet(f"read compare_runs({a} result, {b} result).differences['{metric}'].difference: the "
                       f"estimate of {b} minus {a}, paired on the same seeds (not the difference of two "
                       "rounded table cells)")
    measured = summarise(rb)[metric].estimate
    return correct(f"{d.verdict}; {b} drove at {measured:.1f} % against your prediction of {p:.1f} % "
                   f"({measured - p:+.1f} points off)")


def check_dagger_round(beta, expert_steps, expert_labels, round_: int = 2, steps: int = 1000) -> bool:
    """Exercise 3: in DAgger round ``round_``, the probability that a step executes the expert's
    controls, about how many of ``steps`` steps that is, and how many of the ``steps`` recorded
    frames carry the expert's label (``DaggerDriver`` and ``record_dagger`` say)."""
    from ..drive.drivers.dagger import beta_schedule
    b, n, k = number(beta), number(expert_steps), number(expert_labels)
    want = beta_schedule(round_)
    if b is None or n is None or k is None:
        return not_yet("give three numbers: beta (a probability), the expected steps the expert drives, and the "
                       "recorded frames labelled by the expert; see beta_schedule and notebook 04, section 6")
    if not math.isclose(b, want, abs_tol=1e-9):
        if math.isclose(b, 1 - want, abs_tol=1e-9):
            return not_yet("whose controls does beta give the chance of? Read beta_schedule's and DaggerDriver's "
                           "docstrings")
        return not_yet(f"beta_schedule(i) gives beta for round i: call it for round {round_}")
    if abs(n - want * steps) > 0.02 * steps:
        return not_yet(f"beta is the chance per step; how many of {steps} steps is that on average?")
    if abs(k - steps) > 0.5:
        return not_yet("who labels a frame that the model drove? Read how record_dagger labels the frames it "
                       "records (its manifest's label_mode says it too)")
    return correct(f"beta {want:g}: about {want * steps:.0f} of {steps} steps driven by the expert, all {steps} "
                   "frames labelled by the expert (the model's own states, corrected)")
