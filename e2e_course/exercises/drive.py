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


def check_measurable(answer, a: str, b: str, level: str = "cruise", metric: str = "autonomy_percent", run=None,
                     preset=None) -> bool:
    """Exercise 2: is ``metric`` of driver ``b`` measurably different from driver ``a`` on ``level``
    (paired on the same seeds, 95 % interval excluding 0)? ``answer``: True or False. Reads
    ``eval/<level>/<driver>.json`` of the run folder (``run_suite`` writes them)."""
    from ..evaluation.stats import StatsError, compare_runs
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
    try:
        c = compare_runs(ra, rb, metric=metric, name_a=a, name_b=b)
    except StatsError as exc:
        return not_yet(f"these two runs cannot be compared paired: {exc}")
    d = c.differences[metric]
    if not isinstance(answer, bool):
        return not_yet("answer True (measurably different) or False (no measurable difference)")
    if answer == d.measurable:
        return correct(f"{d.verdict} (difference {d.difference}, 95 % interval over {d.difference.n} seeds)")
    if d.measurable:
        return not_yet("the paired difference's 95 % interval excludes 0: look at compare_runs(...)"
                                  ".differences, not only at the two means")
    return not_yet("the paired difference's 95 % interval covers 0: two means that look apart can "
                              "still be noise over so few seeds")


def check_dagger_round(beta, expert_steps, labels_by, round_: int = 2, steps: int = 1000) -> bool:
    """Exercise 3: in DAgger round ``round_``, the probability that a step executes the expert's
    controls, about how many of ``steps`` steps that is, and who labels the recorded frames."""
    from ..drive.drivers.dagger import beta_schedule
    b, n = number(beta), number(expert_steps)
    want = beta_schedule(round_)
    if b is None or n is None or not isinstance(labels_by, str):
        return not_yet("give beta (a probability), the expected expert steps (a number) and "
                                  "labels_by ('expert' or 'model'); see beta_schedule")
    if not math.isclose(b, want, abs_tol=1e-9):
        if math.isclose(b, 1 - want, abs_tol=1e-9):
            return not_yet("beta is the probability of the *expert's* controls, not the model's")
        return not_yet(f"beta_i = 0.5^i: what is it for round {round_}?")
    if abs(n - want * steps) > 0.02 * steps:
        return not_yet(f"with probability {want:g} per step, about {want:g} x {steps} steps")
    if labels_by.strip().lower() != "expert":
        return not_yet("the recorded label is always what the expert would do in the visited state, "
                                  "whoever drove that step")
    return correct(f"beta {want:g}: about {want * steps:.0f} of {steps} steps driven by the expert, every "
                         "frame labelled by the expert (the model's own states, corrected)")
