"""Every named scenario the course drives in, and the settings they are made of (notebooks 01 and 04).

A :class:`Scenario` is a named override of the road and traffic settings (:data:`SETTINGS`, each
with its type and range) with a purpose and the seeds it is driven on. One table,
:data:`SCENARIOS`, holds them all: the collection conditions the expert records in (cycled per
episode, notebook 01) and the benchmark's levels (each with its own held-out seeds, notebook 04).
The seed ranges keep every use apart:

========================  =====================================================================
collection                0, 1, ... (the expert's recordings; ``collect --seed``)
data-iteration rounds     ``MIX_SEED_BASE`` x round (mix), ``DAGGER_SEED_BASE`` + 1,000 x round
evaluation                ``EVAL_SEED_BASE`` + 1,000 x the level's place in the table
recorded takeovers        ``TAKEOVER_SEED_BASE`` + the episode number
========================  =====================================================================
"""
from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import CourseError

COLLECT_SEED_BASE = 0          # the expert's recordings: seeds 0, 1, ...
MIX_SEED_BASE = 1_000          # mix round r records from seed 1,000 x r
DAGGER_SEED_BASE = 5_000       # DAgger round r drives from seed 5,000 + 1,000 x (r - 1)
EVAL_SEED_BASE = 10_000        # evaluation: never a seed the data was recorded on
TAKEOVER_SEED_BASE = 20_000    # drives whose takeovers are recorded (training data, apart from both)
LEVEL_SEED_STRIDE = 1_000      # each level's held-out seeds start 1,000 after the previous level's
SIMULATION_HZ = 15             # physics and policy steps per simulated s unless simulation_frequency says otherwise


class ScenarioError(CourseError, ValueError):
    """A scenario setting with an unknown name, a wrong type or a value out of range."""


@dataclass(frozen=True)
class Setting:
    """One scenario setting: its type, allowed range (or choices) and what it means."""

    kind: str                  # "int", "float", "bool", "pair" (two floats), "choice"
    lo: float | None = None
    hi: float | None = None
    doc: str = ""
    choices: tuple = ()
    optional: bool = False     # None allowed


SETTINGS: dict[str, Setting] = {
    "lanes_count": Setting("int", 1, 8, "lanes on the road"),
    "lane_width": Setting("float", 2.5, 6.0, "m per lane"),
    "vehicles_count": Setting("int", 0, 60, "traffic vehicles kept around the ego"),
    "traffic_speed": Setting("pair", 5.0, 40.0, "[low, high] m/s of the traffic ahead"),
    "ego_speed": Setting("float", 0.0, 40.0, "m/s of the ego at the start"),
    "curves": Setting("bool", doc="false: one long straight road"),
    "curve_radius_scale": Setting("float", 0.3, 3.0, "multiplies every curve radius (0.5: 300-450 m)"),
    "s_bends": Setting("bool", doc="add left-right-left S-bends to every cycle of the course"),
    "course_cycles": Setting("int", 1, 20, "repetitions of the course's curve cycle (3.5 km each)"),
    "cut_in_rate": Setting("float", 0.0, 12.0, "per minute: a car in a neighbour lane cuts in ahead of the ego"),
    "initial_lane_id": Setting("int", 0, 7, "start lane (null: from the seed)", optional=True),
    "start_station": Setting("float", 0.0, 1e6, "m along the course at the start (null: from the seed)",
                             optional=True),
    "duration": Setting("float", 1.0, 36_000.0, "simulated s before the episode is truncated"),
    "simulation_frequency": Setting("int", 5, 60, "physics steps per simulated s"),
    "policy_frequency": Setting("int", 5, 60, "must equal simulation_frequency: one label per frame"),
    "control_hz": Setting("float", 1.0, 60.0, "how often the driver's command is taken (null: every step)",
                          optional=True),
    "latency_steps": Setting("int", 0, 10, "steps between a frame and its command reaching the car"),
    "lighting": Setting("choice", doc="dashcam light", choices=("day", "dusk", "overcast", "night")),
    "shadows": Setting("float", 0.0, 1.0, "dashcam: density of shadows across the road (0: none)"),
}


def _check_value(name: str, value, s: Setting, where: str):
    rng = f"in [{s.lo:g}, {s.hi:g}]" if s.lo is not None else ""
    if value is None:
        if s.optional:
            return None
        raise ScenarioError(f"{where}: {name} cannot be null ({s.doc})")
    if s.kind == "bool":
        if not isinstance(value, bool):
            raise ScenarioError(f"{where}: {name} must be true or false, got {value!r}")
        return value
    if s.kind == "choice":
        if value not in s.choices:
            raise ScenarioError(f"{where}: {name} must be one of {', '.join(s.choices)}, got {value!r}")
        return value
    if s.kind == "pair":
        ok = isinstance(value, (list, tuple)) and len(value) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        if not ok or not (s.lo <= value[0] <= value[1] <= s.hi):
            raise ScenarioError(f"{where}: {name} must be [low, high] with {s.lo:g} <= low <= high <= {s.hi:g}"
                                f" ({s.doc}), got {value!r}")
        return [float(value[0]), float(value[1])]
    number = isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)
    if not number or (s.kind == "int" and int(value) != value):
        raise ScenarioError(f"{where}: {name} must be a{'' if s.kind == 'float' else ' whole'} number {rng} "
                            f"({s.doc}), got {value!r}")
    if not s.lo <= value <= s.hi:
        raise ScenarioError(f"{where}: {name} must be {rng} ({s.doc}), got {value!r}")
    return int(value) if s.kind == "int" else float(value)


def check_scenario(config: dict | None, where: str = "scenario config") -> dict:
    """``config`` with every setting checked against :data:`SETTINGS` (name, type, range, and the
    rules between settings); raises :class:`ScenarioError` naming the setting and its range."""
    if config is None:
        return {}
    if not isinstance(config, dict):
        raise ScenarioError(f"{where}: expected an object of scenario settings, got {type(config).__name__}")
    out = {}
    for name, value in config.items():
        if name not in SETTINGS:
            near = [k for k in SETTINGS if k.split("_")[0] in name or name.split("_")[0] in k][:4]
            raise ScenarioError(f"{where}: unknown setting {name!r}" + (f" (did you mean {near}?)" if near else "")
                                + f"; known: {', '.join(SETTINGS)}")
        out[name] = _check_value(name, value, SETTINGS[name], where)
    lanes = out.get("lanes_count", 4)
    if out.get("initial_lane_id") is not None and out["initial_lane_id"] >= lanes:
        raise ScenarioError(f"{where}: initial_lane_id must be in [0, {lanes - 1}] for {lanes} lanes, "
                            f"got {out['initial_lane_id']}")
    sim = out.get("simulation_frequency", SIMULATION_HZ)
    pol = out.get("policy_frequency", sim)
    if sim != pol:
        raise ScenarioError(f"{where}: policy_frequency ({pol}) must equal simulation_frequency ({sim}): "
                            "one label per frame")
    if out.get("control_hz") is not None and out["control_hz"] > sim:
        raise ScenarioError(f"{where}: control_hz must be at most simulation_frequency ({sim}), "
                            f"got {out['control_hz']:g}")
    return out


def describe_settings() -> str:
    """The settings table as Markdown (the benchmark page, docs/site/benchmark.md, and notebook 04 show it)."""
    rows = ["| setting | type | range | meaning |", "|---|---|---|---|"]
    for name, s in SETTINGS.items():
        rng = f"{s.lo:g} .. {s.hi:g}" if s.lo is not None else ", ".join(s.choices)
        rows.append(f"| `{name}` | {s.kind}{' or null' if s.optional else ''} | {rng} | {s.doc} |")
    return "\n".join(rows)


# -- the named scenarios ---------------------------------------------------------------------------------
PURPOSES = ("collect", "evaluate")


@dataclass(frozen=True)
class Scenario(Mapping):
    """A named override of :data:`SETTINGS`, read as the mapping of its settings (``{**scenario}``).

    ``purpose``: ``collect`` (a condition the expert records in) or ``evaluate`` (a benchmark
    level); ``seed_base``: the first seed it is driven on."""

    name: str
    purpose: str
    doc: str
    settings: dict = field(default_factory=dict)
    seed_base: int = COLLECT_SEED_BASE

    def __getitem__(self, key):
        return self.settings[key]

    def __iter__(self):
        return iter(self.settings)

    def __len__(self) -> int:
        return len(self.settings)

    def seeds(self, episodes: int) -> list[int]:
        """The first ``episodes`` seeds of this scenario."""
        return list(range(self.seed_base, self.seed_base + episodes))


def _levels(*levels: tuple) -> tuple:
    """Benchmark levels (name, doc, settings), each with held-out seeds 1,000 after the previous one's."""
    return tuple(Scenario(name, "evaluate", doc, settings, EVAL_SEED_BASE + LEVEL_SEED_STRIDE * k)
                 for k, (name, doc, settings) in enumerate(levels))


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("course", "collect", "the preset's traffic on the curved course"),
    Scenario("dense traffic", "collect", "30 cars at 14-22 m/s; neighbours cut in ahead 4 times a minute",
             {"vehicles_count": 30, "traffic_speed": [14.0, 22.0], "cut_in_rate": 4.0}),
    Scenario("tight curves", "collect", "tighter arcs (radii 300-450 m) and S-bends",
             {"curve_radius_scale": 0.5, "s_bends": True}),
    Scenario("dusk", "collect", "dusk light and shadows across the road (the dashcam's light)",
             {"lighting": "dusk", "shadows": 0.5}),
    Scenario("narrow lanes", "collect", "lanes of 3 m, a metre narrower than the course's",
             {"lane_width": 3.0}),
    *_levels(
        ("cruise", "the course as collected: curved 4-lane highway (radii 600-900 m), the preset's traffic", {}),
        ("traffic", "denser and slower traffic (35 cars at 14-20 m/s); neighbours cut in ahead 4 times a minute",
         {"vehicles_count": 35, "traffic_speed": [14.0, 20.0], "cut_in_rate": 4.0}),
        ("curves", "tighter arcs (radii 300-450 m) and S-bends", {"curve_radius_scale": 0.5, "s_bends": True}),
        ("lighting", "dusk, and shadows across the road (the dashcam's light; top-down views see no change)",
         {"lighting": "dusk", "shadows": 0.5}),
        ("lag", "control at 7.5 Hz arriving one step late, the simulator still at 15 Hz (the paper's 5-10 FPS loop)",
         {"control_hz": 7.5, "latency_steps": 1}),
        ("unseen", "3 lanes of 3.5 m: a lane count and width the training data never had",
         {"lanes_count": 3, "lane_width": 3.5}),
        # the hard suite, after the standard levels so that their held-out seeds stay where they were
        ("narrow-traffic", "lanes of 2.75 m in the traffic level's cars (35 at 14-20 m/s), cutting in 8 a minute",
         {"lane_width": 2.75, "vehicles_count": 35, "traffic_speed": [14.0, 20.0], "cut_in_rate": 8.0}),
        ("narrow", "lanes of 2.5 m instead of 4 m: half a metre between two cars on their lane centres",
         {"lane_width": 2.5}),
        ("rush-hour", "rush hour: 45 cars at 10-16 m/s; neighbours cut in ahead 8 times a minute",
         {"vehicles_count": 45, "traffic_speed": [10.0, 16.0], "cut_in_rate": 8.0}),
    ),
)}
CONDITIONS = {n: s for n, s in SCENARIOS.items() if s.purpose == "collect"}    # collection cycles them per episode
LEVELS = {n: s for n, s in SCENARIOS.items() if s.purpose == "evaluate"}       # the benchmark drives each
ALL_CONDITIONS = tuple(CONDITIONS)
# A suite is the levels one benchmark drives. "quick" keeps the two levels the quick preset records
# (the course and tight curves): a first run's small model can be asked to pass them; dense traffic,
# dusk, lag and unseen lanes are the laptop preset's lesson. "hard" is headroom for models that
# pass the standard levels: narrower lanes and rush-hour traffic, which still separate them.
SUITES = {"standard": ("cruise", "traffic", "curves", "lighting", "lag", "unseen"),
          "hard": ("narrow-traffic", "narrow", "rush-hour"),
          "quick": ("cruise", "curves"), "cruise": ("cruise",)}


class LevelError(ScenarioError):
    """An unknown level or suite name."""


def level_names(spec: str | list | tuple) -> list[str]:
    """``"standard"``, ``"cruise,lag"`` or a list -> level names; an unknown one lists the known ones."""
    names = list(SUITES[spec]) if isinstance(spec, str) and spec in SUITES else \
        (spec.split(",") if isinstance(spec, str) else list(spec))
    unknown = [n for n in names if n not in LEVELS]
    if unknown or not names:
        raise LevelError(f"unknown level {unknown[0] if unknown else spec!r}; {known_levels()}")
    return names


def known_levels() -> str:
    """``levels: cruise, ...; suites: standard, ...`` (the ``--suite`` help and the unknown-level error)."""
    return f"levels: {', '.join(LEVELS)}; suites: {', '.join(SUITES)}"


def level_scenario(name: str, vehicles_count: int, seconds: float) -> dict:
    """Level ``name``'s settings on top of ``vehicles_count`` cars of traffic, checked; ``duration``
    leaves 5 s after the ``seconds`` an evaluation episode drives."""
    return check_scenario({"vehicles_count": vehicles_count, **LEVELS[name], "duration": seconds + 5},
                          where=f"level {name!r}")


def levels_table(suite: str = "standard") -> str:
    """The levels of ``suite`` (a suite or a comma list of levels) as Markdown (the benchmark page,
    docs/site/benchmark.md, and notebook 04)."""
    rows = ["| level | what changes | scenario settings |", "|---|---|---|"]
    for level in (LEVELS[n] for n in level_names(suite)):
        cfg = ", ".join(f"`{k}`: {json.dumps(v)}" for k, v in level.items()) or "(none)"
        rows.append(f"| `{level.name}` | {level.doc} | {cfg} |")
    return "\n".join(rows)
