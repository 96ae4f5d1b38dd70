"""Closed-loop evaluation: drive N held-out episodes and score them (notebook 04).

The metrics follow the paper (Fig. 9: time driven before going completely out of the lane
or hitting a vehicle) and NVIDIA's PilotNet paper (autonomy: every failure is an
intervention that costs 6 s; ``(1 - interventions * 6 / elapsed) * 100``). Each episode
runs with ``on_failure="reset"``: the car is put back on its lane centre and drives on, so
one run gives both the time to the first failure and the autonomy over the whole episode.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

import numpy as np
from tqdm.auto import tqdm

from .loop import EpisodeSummary, Observer, run_episode
from .presets import EVAL_SEED_BASE, INTERVENTION_COST_S
from .scenario import ScenarioError, check_scenario

METRIC_KEYS = ("episodes", "mean_time_to_failure_s", "median_time_to_failure_s", "autonomy_percent",
               "collisions", "lane_departures", "mean_abs_lateral_offset_m", "fps", "model_latency_ms_p50")


class TraceObserver(Observer):
    """Per-step traces of one episode: time, lateral offset, speed, steering, throttle."""

    def __init__(self):
        self.rows: list[tuple] = []

    def episode_start(self, summary, obs) -> None:
        self.rows = []

    def step(self, obs, decision, next_obs) -> None:
        s = next_obs.status
        self.rows.append((s.time, np.nan if s.lateral_offset is None else s.lateral_offset, s.speed,
                          decision.controls.steering, decision.controls.throttle,
                          float(s.collided or s.out_of_lane)))

    def arrays(self) -> dict[str, np.ndarray]:
        a = np.array(self.rows, float).reshape(-1, 6)
        return dict(zip(("time", "lateral_offset", "speed", "steering", "throttle", "failure"), a.T))


def autonomy_percent(interventions: int, elapsed_s: float, cost_s: float = INTERVENTION_COST_S) -> float:
    """PilotNet's autonomy: ``(1 - interventions * cost / elapsed) * 100``, floored at 0."""
    if elapsed_s <= 0:
        return 0.0
    return max(0.0, (1.0 - interventions * cost_s / elapsed_s) * 100.0)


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
    autonomy_percent: float
    mean_abs_lateral_offset_m: float
    mean_speed_mps: float
    fps: float
    latency_ms_p50: float
    latency_ms_p95: float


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
        autonomy_percent=autonomy_percent(summary.failures, summary.time),
        mean_abs_lateral_offset_m=float(np.abs(lat).mean()) if len(lat) else math.nan,
        mean_speed_mps=float(trace["speed"].mean()) if len(trace["speed"]) else math.nan,
        fps=summary.fps, latency_ms_p50=float(np.percentile(ms, 50)) if len(ms) else math.nan,
        latency_ms_p95=float(np.percentile(ms, 95)) if len(ms) else math.nan)


def aggregate(episodes: list[EpisodeMetrics]) -> dict:
    """The per-driver table: means and medians over episodes plus the per-episode rows."""
    ttf = np.array([e.time_to_failure_s for e in episodes])
    elapsed = sum(e.duration_s for e in episodes)
    failures = sum(e.collisions + e.lane_departures + e.driver_failures for e in episodes)
    w = np.array([e.duration_s for e in episodes])

    def wmean(name):
        v = np.array([getattr(e, name) for e in episodes], float)
        ok = np.isfinite(v) & (w > 0)
        return float(np.average(v[ok], weights=w[ok])) if ok.any() else math.nan
    lat_p50 = [e.latency_ms_p50 for e in episodes if math.isfinite(e.latency_ms_p50)]
    lat_p95 = [e.latency_ms_p95 for e in episodes if math.isfinite(e.latency_ms_p95)]
    return {
        "episodes": len(episodes),
        "mean_time_to_failure_s": float(ttf.mean()) if len(ttf) else math.nan,
        "median_time_to_failure_s": float(np.median(ttf)) if len(ttf) else math.nan,
        "episodes_without_failure": int(sum(not e.failed for e in episodes)),
        "autonomy_percent": autonomy_percent(failures, elapsed),
        "interventions": int(failures),
        "collisions": int(sum(e.collisions for e in episodes)),
        "lane_departures": int(sum(e.lane_departures for e in episodes)),
        "driver_failures": int(sum(e.driver_failures for e in episodes)),
        "elapsed_s": float(elapsed),
        "distance_m": float(sum(e.distance_m for e in episodes)),
        "mean_abs_lateral_offset_m": wmean("mean_abs_lateral_offset_m"),
        "mean_speed_mps": wmean("mean_speed_mps"),
        "fps": wmean("fps"),
        "model_latency_ms_p50": float(np.median(lat_p50)) if lat_p50 else math.nan,
        "model_latency_ms_p95": float(np.median(lat_p95)) if lat_p95 else math.nan,
        "per_episode": [asdict(e) for e in episodes],
    }


def finite_json(obj):
    """``obj`` with NaN/inf floats replaced by ``None`` (JSON has no NaN)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    return obj


def held_out_seeds(n: int, seed: int = EVAL_SEED_BASE) -> list[int]:
    return list(range(seed, seed + n))


def evaluate(driver, backend, episodes: int = 10, seed: int = EVAL_SEED_BASE, duration: float = 60.0,
             observers=(), progress: bool = True, keep_traces: bool = False, desc: str | None = None) -> dict:
    """Drive ``episodes`` episodes on seeds ``seed, seed+1, ...`` and return :func:`aggregate`'s dict
    (plus ``traces`` per episode when ``keep_traces``)."""
    trace = TraceObserver()
    rows, traces = [], []
    bar = tqdm(held_out_seeds(episodes, seed), desc=desc or f"evaluate {getattr(driver, 'name', 'driver')}",
               unit="episode", disable=not progress)
    for k, s in enumerate(bar):
        summary = run_episode(backend, driver, [trace, *observers], seed=s, episode=k, duration=duration,
                              on_failure="reset")
        arrays = trace.arrays()
        rows.append(episode_metrics(summary, arrays))
        if keep_traces:
            traces.append(arrays)
        bar.set_postfix(ttf=f"{rows[-1].time_to_failure_s:.0f}s", failures=summary.failures)
    result = aggregate(rows)
    if keep_traces:
        result["traces"] = traces
    return result


def load_scenario_config(text_or_path, option: str = "--scenario-config") -> dict:
    """``--scenario-config``: a JSON object (inline or a file) of scenario settings, each checked
    by :func:`~e2e_course.scenario.check_scenario`; errors name the option and the key."""
    from pathlib import Path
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
