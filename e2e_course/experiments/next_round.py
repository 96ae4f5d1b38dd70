"""What the next round of Fig. 9 records, chosen by what failed in the last one (notebook 04).

One rule table, :data:`ROUND_RULES`: each failure of the last round's evaluation, by its kind and
the level it happened on, picks the strategy the expert records more of and the collection
condition it records in (the first rule that matches):

=================================  ===========  ===============
what failed                        strategy     condition
=================================  ===========  ===============
a collision in low light           braking      dusk
a lane departure in low light      recovery     dusk
a rear-end (any collision)         braking      dense traffic
a lane departure on curves         recovery     tight curves
a lane departure on narrow lanes   recovery     narrow lanes
a lane departure anywhere else     recovery     course
=================================  ===========  ===============

A level is "in low light", "on curves" or "on narrow lanes" by its settings in the scenario table,
so a new level needs no new rule. The ``mix`` way moves points of the strategy mix towards the
strategies the failures chose (:func:`~e2e_course.evaluation.metrics.propose_mix`) and cycles the
conditions they chose, most failures first; the ``dagger`` way drives its rollouts on the levels
that failed, more rollouts where more failed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..evaluation.metrics import propose_mix
from ..sim.scenarios import LEVELS

COLLISIONS = ("rear-end", "hit from behind", "side collision", "collision")
EDGES = ("left edge", "right edge")
CONDITION_SLOTS = 4            # a round cycles at most this many collection conditions per cycle of episodes


def _low_light(settings: dict) -> bool:
    return settings.get("lighting") in ("dusk", "night")


def _curved(settings: dict) -> bool:
    return bool(settings.get("s_bends")) or settings.get("curve_radius_scale", 1.0) < 1.0


def _narrow(settings: dict) -> bool:
    return settings.get("lane_width", 4.0) < 3.5


PLACES = {"in low light": _low_light, "on curves": _curved, "on narrow lanes": _narrow, "anywhere": lambda s: True}


@dataclass(frozen=True)
class RoundRule:
    """Failures of ``kinds`` on a level ``where`` (a test of :data:`PLACES`) ask for more ``strategy``
    frames recorded in the collection condition ``condition``."""

    kinds: tuple
    where: str
    strategy: str
    condition: str

    def matches(self, kind: str, level: str) -> bool:
        return kind in self.kinds and PLACES[self.where](dict(LEVELS[level].settings))


ROUND_RULES = (
    RoundRule(COLLISIONS, "in low light", "braking", "dusk"),
    RoundRule(EDGES, "in low light", "recovery", "dusk"),
    RoundRule(COLLISIONS, "anywhere", "braking", "dense traffic"),
    RoundRule(EDGES, "on curves", "recovery", "tight curves"),
    RoundRule(EDGES, "on narrow lanes", "recovery", "narrow lanes"),
    RoundRule(EDGES, "anywhere", "recovery", "course"),
)


def rule_for(kind: str, level: str) -> RoundRule | None:
    """The first rule of :data:`ROUND_RULES` for a failure of ``kind`` on ``level`` (None: a driver
    failure or a takeover, which no recording fixes)."""
    return next((r for r in ROUND_RULES if r.matches(kind, level)), None)


def failures_by_level(suite: dict, drivers) -> dict:
    """{level: {failure kind: count}} of ``drivers``' episodes in a suite result, all drivers together."""
    out = {}
    for level, res in suite["levels"].items():
        kinds = out.setdefault(level, {})
        for name in drivers:
            for row in res["drivers"][name]["per_episode"]:
                for kind in row["failure_kinds"]:
                    kinds[kind] = kinds.get(kind, 0) + 1
    return out


@dataclass(frozen=True)
class MixChoice:
    """What a mix round records: the strategy ``mix``, the ``conditions`` cycled per episode, and
    the sentence of the round's notes that says why."""

    mix: dict
    conditions: tuple
    why: str


def next_mix_round(failures: dict, mix: dict, fallback: tuple = ("course",)) -> MixChoice:
    """The next mix round from the last round's ``failures`` ({level: {kind: count}}): the rules'
    strategies move the ``mix`` (:func:`propose_mix`), their conditions are cycled in proportion to
    the failures that chose them; without a failure a rule answers, ``mix`` and ``fallback`` stay."""
    by_strategy, by_condition, seen = {"braking": 0, "recovery": 0}, {}, []
    for level, kinds in failures.items():
        for kind, n in kinds.items():
            rule = rule_for(kind, level)
            if rule is None or n <= 0:
                continue
            by_strategy[rule.strategy] += n
            by_condition[rule.condition] = by_condition.get(rule.condition, 0) + n
            seen.append(f"{n} {kind} on {level}")
    if not by_condition:
        return MixChoice(dict(mix), tuple(fallback), "no failure a recording can fix: keep the mix and the "
                                                     f"conditions ({', '.join(fallback)})")
    new, moved = propose_mix({"collisions": by_strategy["braking"], "lane_departures": by_strategy["recovery"]}, mix)
    conditions = weighted_cycle(by_condition, CONDITION_SLOTS)
    why = (f"failures {', '.join(seen)} -> braking {by_strategy['braking']}, recovery {by_strategy['recovery']}: "
           f"{moved}; record in {', '.join(conditions)}")
    return MixChoice(new, conditions, why)


def weighted_cycle(counts: dict, slots: int) -> tuple:
    """Names of ``counts`` repeated in proportion to their counts over ``slots`` (largest remainders,
    each name at least once, most counted first, the shortest such cycle): the conditions a round
    cycles per episode."""
    order = sorted(counts, key=lambda k: (-counts[k], k))
    if len(order) >= slots:
        return tuple(order)
    repeats = shares(counts, order, slots)
    common = math.gcd(*repeats)            # 4 x course is 1 x course, 2 + 2 is 1 + 1
    return tuple(name for name, n in zip(order, repeats) for _ in range(n // common))


def shares(counts: dict, order: list, total: int) -> list:
    """``total`` split over ``order`` in proportion to ``counts`` (largest remainders), each at least 1."""
    whole = sum(counts[k] for k in order)
    exact = [counts[k] * (total - len(order)) / whole for k in order]
    got = [1 + math.floor(x) for x in exact]
    for i in sorted(range(len(order)), key=lambda i: (-(exact[i] - math.floor(exact[i])), i))[:total - sum(got)]:
        got[i] += 1
    return got


def dagger_levels(failures: dict, rollouts: int) -> dict:
    """{level: rollouts} of a DAgger round: ``rollouts`` split over the levels in proportion to the
    model's failures there (each failing level at least one); every level alike when none failed."""
    failing = {level: sum(kinds.values()) for level, kinds in failures.items() if sum(kinds.values()) > 0}
    counts = failing or {level: 1 for level in failures}
    order = sorted(counts, key=lambda k: (-counts[k], k))[:rollouts]
    return dict(zip(order, shares(counts, order, rollouts)))
