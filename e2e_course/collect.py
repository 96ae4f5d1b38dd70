"""Record an expert dataset on the highway backend (``e2e-course collect``; notebook 01)."""
from __future__ import annotations

from dataclasses import dataclass

from tqdm.auto import tqdm

from .backends import make_backend
from .dataset import DatasetError
from .drivers.expert import ExpertDriver, parse_mix
from .loop import Observer, run_episode
from .presets import DEFAULT_VIEW, get_preset
from .recorder import DatasetRecorder


class ProgressBar(Observer):
    """A tqdm bar over recorded frames."""

    def __init__(self, total: int, initial: int = 0, desc: str = "collect", disable: bool = False):
        self.bar = tqdm(total=total, initial=initial, desc=desc, unit="frame", disable=disable)

    def step(self, obs, decision, next_obs) -> None:
        self.bar.update(1)

    def episode_end(self, summary) -> None:
        self.bar.set_postfix(episode=summary.episode, collisions=summary.collisions)

    def close(self) -> None:
        self.bar.close()


@dataclass
class CollectResult:
    out: str
    frames: int
    new_frames: int
    episodes: int
    collisions: int
    lane_departures: int
    per_strategy: dict


def collect(out, frames: int | None = None, seed: int = 0, mix=None, preset: str | None = None,
            label_mode: str = "corrective", view: str = DEFAULT_VIEW, scenario: dict | None = None,
            episode_seconds: float | None = None, progress: bool = True, flush_seconds: float = 1.0,
            backend=None) -> CollectResult:
    """Drive the scripted expert until ``out`` holds ``frames`` frames (resuming what is there).

    Episodes start on seeds ``seed, seed+1, ...`` (after the seeds already in ``out``) and
    cycle through the start lanes, so no lane dominates.
    """
    p = get_preset(preset)
    frames = int(frames if frames is not None else p.collect_frames)
    if frames <= 0:
        raise DatasetError(f"--frames must be a positive number of frames, got {frames}")
    mix = parse_mix(mix)
    scenario = {"vehicles_count": p.vehicles_count, **(scenario or {})}
    backend = backend or make_backend("highway", scenario=scenario, view=view)
    recorder = DatasetRecorder(out, backend.frame_shape, backend.name, backend.fps, flush_seconds=flush_seconds,
                               extra={"label_mode": label_mode, "view": view, "scenario": scenario,
                                      "mix": mix, "driver": "expert"})
    before = recorder.frames_recorded
    seeds = recorder.manifest["seeds"]
    next_seed = max(seed, max(seeds) + 1) if seeds else seed
    driver = ExpertDriver(mix=mix, label_mode=label_mode, seed=next_seed)
    for k, n in recorder.manifest["counts"]["per_strategy"].items():     # resume keeps the mix on target
        if k in driver.frames:
            driver.frames[k] = n
    bar = ProgressBar(frames, initial=min(before, frames), disable=not progress)
    lanes = getattr(backend, "lanes_count", 1)
    episode = recorder.next_episode
    try:
        while recorder.frames_recorded < frames:
            if hasattr(backend, "start_lane"):
                backend.start_lane = episode % lanes
            run_episode(backend, driver, [recorder, bar], seed=next_seed, episode=episode,
                        duration=episode_seconds or p.episode_seconds, on_failure="stop",
                        should_stop=lambda: recorder.frames_recorded >= frames)
            episode += 1
            next_seed += 1
    finally:
        recorder.close()
        bar.close()
    m = recorder.manifest
    return CollectResult(str(out), m["counts"]["frames"], m["counts"]["frames"] - before, len(m["episodes"]),
                         m["collisions"], m["unintended_lane_departures"], dict(m["counts"]["per_strategy"]))
