"""Closed-loop evaluation: drive N held-out episodes and score them (notebook 04).

The metrics follow the paper (Fig. 9: time driven before going completely out of the lane
or hitting a vehicle) and NVIDIA's PilotNet paper (autonomy: every failure is an
intervention that costs 6 s; ``(1 - failures * 6 / elapsed) * 100``), counted by the loop's
one failure rule (:class:`~e2e_course.drive.loop.EpisodeSummary`). Each episode runs with
``on_failure="reset"``: the car is put back on its lane centre and drives on, so one run
gives both the time to the first failure and the autonomy over the whole episode. Every
result carries the 95 % intervals of its summaries (:func:`~e2e_course.evaluation.stats.with_intervals`).
"""
from __future__ import annotations

import copy
import json
import math
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from ..drive.lockstep import run_lockstep
from ..drive.loop import EpisodeRules, EpisodeSummary, Observer, autonomy_percent
from ..drive.video import overlay
from ..files import atomic_write_bytes
from ..presets import DEFAULT_VIEW, STEERING_GAIN, THROTTLE_CAP, get_preset
from ..progress import progress_bar
from ..sim.scenarios import EVAL_SEED_BASE, ScenarioError, check_scenario
from .stats import with_intervals

METRIC_KEYS = ("episodes", "mean_time_to_failure_s", "median_time_to_failure_s", "autonomy_percent",
               "collisions", "lane_departures", "mean_abs_lateral_offset_m", "fps", "model_latency_ms_p50")


class TraceObserver(Observer):
    """Per-step traces of one episode: time, lateral offset, speed, steering, throttle, failure, lane."""

    def __init__(self):
        self.rows: list[tuple] = []

    def episode_start(self, summary, obs) -> None:
        self.rows = []

    def lane(self) -> TraceObserver:
        return TraceObserver()

    def step(self, obs, decision, next_obs) -> None:
        s = next_obs.status
        self.rows.append((s.time, np.nan if s.lateral_offset is None else s.lateral_offset, s.speed,
                          decision.controls.steering, decision.controls.throttle,
                          float(s.collided or s.out_of_lane), -1 if s.lane_index is None else s.lane_index))

    def arrays(self) -> dict[str, np.ndarray]:
        a = np.array(self.rows, float).reshape(-1, 7)
        return dict(zip(("time", "lateral_offset", "speed", "steering", "throttle", "failure", "lane"), a.T))


@dataclass(frozen=True)
class EvalConfig:
    """Everything an evaluation or the benchmark suite depends on but the drivers (notebook 04).

    ``episodes`` of ``seconds`` simulated s each, in ``vehicles_count`` cars of traffic; one
    scenario drives seeds ``seed, seed + 1, ...``, the suite each of ``levels``' own held-out
    seeds. ``gain`` and ``cap`` are the paper's inference rule for model drivers; ``workers``
    evaluation processes run the suite's (driver, level) jobs, each driving ``batch`` episodes in
    lockstep (:func:`~e2e_course.drive.lockstep.auto_batch` when None). :meth:`from_preset` fills it,
    ``levels`` with the preset's suite."""

    preset: str
    episodes: int
    seconds: float
    vehicles_count: int
    seed: int = EVAL_SEED_BASE
    levels: str | tuple = "standard"
    gain: float = STEERING_GAIN
    cap: float = THROTTLE_CAP
    view: str = DEFAULT_VIEW
    workers: int = 1
    batch: int | None = None      # episodes a worker drives side by side; None: chosen from the model's cost
    progress: bool = True

    @classmethod
    def from_preset(cls, preset=None, **overrides) -> "EvalConfig":
        """The preset's evaluation sizes; ``overrides`` that are not None replace fields."""
        p = get_preset(preset)
        config = cls(p.name, p.eval_episodes, p.eval_seconds, p.vehicles_count, levels=p.suite)
        return replace(config, **{k: v for k, v in overrides.items() if v is not None})

    @property
    def seeds(self) -> list[int]:
        """The seeds of a one-scenario evaluation."""
        return list(range(self.seed, self.seed + self.episodes))


@dataclass
class EpisodeMetrics:
    seed: int
    duration_s: float
    time_to_failure_s: float       # the first failure, or the whole episode if none
    failed: bool
    distance_m: float
    collisions: int
    lane_departures: int
    driver_failures: int
    interventions: int             # a person took over
    failures: int                  # all of them, the loop's rule
    autonomy_percent: float
    mean_abs_lateral_offset_m: float
    mean_speed_mps: float
    fps: float
    latency_ms_p50: float
    latency_ms_p95: float
    failure_kinds: list = field(default_factory=list)


def episode_metrics(summary: EpisodeSummary, trace: dict[str, np.ndarray]) -> EpisodeMetrics:
    """Score one episode from its loop summary and traces (known answers in tests/test_evaluate.py)."""
    first = summary.failure_times[0] if summary.failure_times else summary.time
    lat = trace["lateral_offset"]
    lat = lat[np.isfinite(lat)]
    ms = np.asarray(summary.driver_ms, float)
    return EpisodeMetrics(
        seed=summary.seed, duration_s=summary.time, time_to_failure_s=float(first),
        failed=bool(summary.failure_times), distance_m=summary.distance, collisions=summary.collisions,
        lane_departures=summary.lane_departures, driver_failures=summary.driver_failures,
        interventions=summary.interventions, failures=summary.failures, autonomy_percent=summary.autonomy_percent,
        mean_abs_lateral_offset_m=float(np.abs(lat).mean()) if len(lat) else math.nan,
        mean_speed_mps=float(trace["speed"].mean()) if len(trace["speed"]) else math.nan,
        fps=summary.fps, latency_ms_p50=float(np.percentile(ms, 50)) if len(ms) else math.nan,
        latency_ms_p95=float(np.percentile(ms, 95)) if len(ms) else math.nan,
        failure_kinds=list(summary.failure_kinds))


def aggregate(episodes: list[EpisodeMetrics]) -> dict:
    """The per-driver table: means and medians over episodes, their 95 % intervals, and the
    per-episode rows."""
    ttf = np.array([e.time_to_failure_s for e in episodes])
    elapsed = sum(e.duration_s for e in episodes)
    failures = sum(e.failures for e in episodes)
    w = np.array([e.duration_s for e in episodes])

    def wmean(name):
        v = np.array([getattr(e, name) for e in episodes], float)
        ok = np.isfinite(v) & (w > 0)
        return float(np.average(v[ok], weights=w[ok])) if ok.any() else math.nan
    lat_p50 = [e.latency_ms_p50 for e in episodes if math.isfinite(e.latency_ms_p50)]
    lat_p95 = [e.latency_ms_p95 for e in episodes if math.isfinite(e.latency_ms_p95)]
    return with_intervals({
        "episodes": len(episodes),
        "mean_time_to_failure_s": float(ttf.mean()) if len(ttf) else math.nan,
        "median_time_to_failure_s": float(np.median(ttf)) if len(ttf) else math.nan,
        "episodes_without_failure": int(sum(not e.failed for e in episodes)),
        "autonomy_percent": autonomy_percent(failures, elapsed),
        "failures": int(failures),
        "collisions": int(sum(e.collisions for e in episodes)),
        "lane_departures": int(sum(e.lane_departures for e in episodes)),
        "driver_failures": int(sum(e.driver_failures for e in episodes)),
        "interventions": int(sum(e.interventions for e in episodes)),
        "failure_kinds": _count_kinds(episodes),
        "elapsed_s": float(elapsed),
        "distance_m": float(sum(e.distance_m for e in episodes)),
        "mean_abs_lateral_offset_m": wmean("mean_abs_lateral_offset_m"),
        "mean_speed_mps": wmean("mean_speed_mps"),
        "fps": wmean("fps"),
        "model_latency_ms_p50": float(np.median(lat_p50)) if lat_p50 else math.nan,
        "model_latency_ms_p95": float(np.median(lat_p95)) if lat_p95 else math.nan,
        "per_episode": [asdict(e) for e in episodes],
    })


def _count_kinds(episodes) -> dict:
    kinds: dict = {}
    for e in episodes:
        for k in e.failure_kinds:
            kinds[k] = kinds.get(k, 0) + 1
    return dict(sorted(kinds.items()))


class FailureGallery(Observer):
    """Keeps the last ``seconds`` of frames and controls, and for each failure saves a strip of
    ``frames`` of them (controls drawn, the failure's kind in the title) as a PNG under ``out``
    (at most ``limit`` per gallery). ``saliency`` (frame -> RGB overlay) adds a second row with
    the model's saliency map of the same frames (notebook 06)."""

    def __init__(self, out, name: str, fps: float, seconds: float = 2.0, frames: int = 6, limit: int = 12,
                 saliency=None):
        self.out, self.name, self.frames, self.limit, self.saliency = Path(out), name, frames, limit, saliency
        self.recent = deque(maxlen=max(1, int(round(seconds * fps))))
        self.saved: list[dict] = []
        self.seed = None

    def episode_start(self, summary, obs) -> None:
        self.recent.clear()
        self.seed = summary.seed

    def lane(self) -> FailureGallery:
        """A gallery for another episode driven at the same time, saving into the same list and limit."""
        twin = copy.copy(self)
        twin.recent, twin.seed = deque(maxlen=self.recent.maxlen), None
        return twin

    def step(self, obs, decision, next_obs) -> None:
        self.recent.append((obs.frame, decision.controls))
        s = next_obs.status
        if (s.collided or s.out_of_lane) and len(self.saved) < self.limit:
            kind = s.failure_kind or "failure"
            path = self.out / f"{self.name}-seed{self.seed}-t{s.time:05.1f}.png"
            save_strip(path, list(self.recent), self.frames, f"{self.name}: {kind} at {s.time:.1f} s (seed {self.seed})",
                       self.saliency)
            self.saved.append({"seed": self.seed, "time": s.time, "kind": kind, "image": path.name})


def save_strip(path: Path, recent: list, n: int, title: str, saliency=None) -> Path:
    """``n`` frames evenly spaced over ``recent`` [(frame, controls)], side by side, as one PNG."""

    picks = [recent[int(i)] for i in np.linspace(0, len(recent) - 1, min(n, len(recent)))]
    rows = [np.concatenate([overlay(f, c.steering, c.throttle, 2) for f, c in picks], axis=1)]
    if saliency is not None:
        rows.append(np.concatenate([cv2.resize(saliency(f), None, fx=2, fy=2) for f, _ in picks], axis=1))
    img = np.concatenate(rows, axis=0)
    banner = np.full((22, img.shape[1], 3), 30, np.uint8)
    cv2.putText(banner, title, (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    img = np.concatenate([banner, img], axis=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, png = cv2.imencode(".png", img[..., ::-1])
    atomic_write_bytes(path, lambda f: f.write(png.tobytes()))
    return path


def finite_json(obj):
    """``obj`` with NaN/inf floats replaced by ``None`` (JSON has no NaN)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    return obj


def evaluate(driver, backend, config: EvalConfig, observers=(), keep_traces: bool = False,
             desc: str | None = None) -> dict:
    """Drive ``config.episodes`` episodes of ``config.seconds`` on seeds ``config.seed, +1, ...``
    and return :func:`aggregate`'s dict (plus ``traces`` per episode when ``keep_traces``).
    ``backend`` may be a list of backends: as many episodes are then driven side by side
    (:func:`~e2e_course.drive.lockstep.run_lockstep`)."""
    backends = list(backend) if isinstance(backend, (list, tuple)) else [backend]
    bar = progress_bar(total=config.episodes, desc=desc or f"evaluate {getattr(driver, 'name', 'driver')}",
                       unit="episode", disable=not config.progress)

    def shown(row, summary, arrays):
        bar.set_postfix(ttf=f"{row.time_to_failure_s:.0f}s", failures=summary.failures)
        bar.update(1)
    scored = score_episodes(driver, backends, list(config.seeds), config.seconds, observers, shown)
    bar.close()
    result = aggregate([row for row, _ in scored])
    if keep_traces:
        result["traces"] = [arrays for _, arrays in scored]
    return result


def score_episodes(driver, backends: list, seeds: list, duration: float, observers=(), on_scored=None) -> list:
    """(EpisodeMetrics, traces) of one episode per seed, ``len(backends)`` driven side by side, with
    failures reset as an intervention; ``on_scored(row, summary, traces)`` as each one ends."""
    scored = [None] * len(seeds)

    def ended(run):
        arrays = run.observers[0].arrays()
        scored[run.summary.episode] = (episode_metrics(run.summary, arrays), arrays)
        if on_scored is not None:
            on_scored(scored[run.summary.episode][0], run.summary, arrays)
    run_lockstep(backends, driver, seeds, EpisodeRules(duration=duration, on_failure="reset"),
                 [TraceObserver(), *observers], on_end=ended)
    return scored


def load_scenario_config(text_or_path, option: str = "--scenario-config") -> dict:
    """``--scenario-config``: a JSON object (inline or a file) of scenario settings, each checked
    by :func:`~e2e_course.sim.scenarios.check_scenario`; errors name the option and the key."""
    if text_or_path is None:
        return {}
    if isinstance(text_or_path, dict):
        return check_scenario(text_or_path, where=option)
    text = str(text_or_path)
    where = option
    if not text.lstrip().startswith("{"):
        path = Path(text)
        if not path.is_file():
            raise ScenarioError(f"{option}: {text}: no such file (expected a JSON file or an inline JSON object)")
        text, where = path.read_text(), f"{option} {path}"
    try:
        cfg = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{where}: not valid JSON ({exc})") from None
    return check_scenario(cfg, where=where)


def propose_mix(metrics: dict, mix: dict, step: float = 10.0) -> tuple[dict, str]:
    """The paper's iteration: which failure dominates, and a new strategy mix to collect with.

    More ``recovery`` data when lane departures dominate, more ``braking`` data when
    collisions do; the percentage points come from ``lane_center`` (kept at >= 20 %).
    """
    dep, col = metrics.get("lane_departures", 0), metrics.get("collisions", 0)
    new = dict(mix)
    if dep == 0 and col == 0:
        return new, "no failures: keep the mix (try harder conditions with --scenario-config)"
    target = "recovery" if dep >= col else "braking"
    moved = min(step, max(new["lane_center"] - 20.0, 0.0))
    if moved == 0:
        other = "braking" if target == "recovery" else "recovery"
        moved = min(step, max(new[other] - 10.0, 0.0))
        new[other] -= moved
    else:
        new["lane_center"] -= moved
    new[target] += moved
    why = (f"lane departures ({dep}) dominate collisions ({col})" if target == "recovery"
           else f"collisions ({col}) dominate lane departures ({dep})")
    return new, f"{why}: move {moved:g} points to {target}"
