"""Record an expert dataset on the highway backend (``e2e-course collect``; notebook 01)."""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from tqdm.auto import tqdm

from ..controls import STEERING_MAX, Controls
from ..data.dataset import MANIFEST, DatasetError
from ..drive.backends import make_backend
from ..drive.drivers.expert import WHEELBASE, ExpertDriver, parse_mix
from ..drive.loop import Observer, run_episode
from ..files import atomic_write_json
from ..presets import DEFAULT_VIEW, get_preset
from ..sim.env import STEERING_RANGE
from ..sim.scenarios import CONDITIONS
from .recorder import DatasetRecorder
from .recorder_process import ProcessRecorder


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


RETURN_SECONDS = 2.0       # NVIDIA: side-camera labels steer back to the centre in 2 s


def side_camera_label(label: Controls, shift_m: float, speed: float, seconds: float = RETURN_SECONDS) -> Controls:
    """The label for a frame seen from a camera ``shift_m`` to the right (+) of the car.

    Such a frame looks like the car is ``shift_m`` further right. The label adds the steering
    that starts a smooth return, in ``seconds``, to where the centre camera is and to its
    heading: along the path ``y(x) = d/2 * (1 + cos(pi x / L))`` with ``L = v * seconds``, whose
    curvature at the start is ``k = pi^2 d / (2 L^2)``. The car's wheel angle for a curvature
    is ``wheelbase * k`` (5 m), and a full stick is 0.05 rad, so the correction in stick units
    is ``-100 * 5 * pi^2 * d / (2 * 0.05 * (v * seconds)^2)``: about -20 per metre at 25 m/s.
    """
    length = max(speed, 5.0) * seconds
    curvature = math.pi ** 2 * shift_m / (2 * length ** 2)
    correction = -WHEELBASE * curvature / STEERING_RANGE * STEERING_MAX
    return Controls.clipped(label.steering + correction, label.throttle)


class SideCameraRecorder(Observer):
    """Records the side cameras' frames of each step (``obs.status.extra["side_frames"]``, from a
    backend made with ``side_cameras=(-d, d)``) with :func:`side_camera_label` labels, tagged
    ``side_camera``, into the same dataset as the centre camera."""

    def __init__(self, recorder: DatasetRecorder):
        self.recorder = recorder

    def step(self, obs, decision, next_obs) -> None:
        s = obs.status
        for shift, frame in s.extra.get("side_frames", {}).items():
            lat = None if s.lateral_offset is None else s.lateral_offset + shift
            self.recorder.record(frame, side_camera_label(decision.target, shift, s.speed), s, "side_camera",
                                 decision.controls, lateral_offset=lat, step=self.recorder.last_step)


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
            side_cameras: float | None = None, workers: int = 1, seed_stride: int = 1,
            frame_encoding: str | None = None, backend=None, conditions=None,
            render_process: bool | None = None) -> CollectResult:
    """Drive the scripted expert until ``out`` holds ``frames`` frames (resuming what is there).

    Episodes start on seeds ``seed, seed + seed_stride, ...`` (after the seeds already in
    ``out``) and cycle through the start lanes, so no lane dominates. ``side_cameras=d`` also
    records the same instants from cameras ``d`` m left and right (dashcam view), labelled by
    :func:`side_camera_label`; they count towards ``frames`` (default: the preset's
    ``side_cameras_m`` in the dashcam view; 0 turns them off). ``workers=N`` runs N simulator
    processes (:func:`collect_parallel`). ``frame_encoding="png"`` stores each frame as a PNG
    (lossless, several times smaller; see ``bench/storage.py``). ``conditions``: names of
    :data:`~e2e_course.presets.CONDITIONS` cycled per episode (default: the preset's
    ``collect_conditions``); ``scenario`` settings override theirs. ``render_process``: draw the
    dashcam frames and write the dataset in a second process while the simulator steps on
    (:mod:`~e2e_course.record.recorder_process`; the same dataset; ``bench/collect.py``: 0.93x of bare
    highway-env stepping against 0.74x in place);
    default (None): where it can, i.e. on Linux and macOS with one simulator process and no
    ``backend`` given; False: in the simulator's process.
    """
    p = get_preset(preset)
    frames = int(frames if frames is not None else p.collect_frames)
    if frames <= 0:
        raise DatasetError(f"--frames must be a positive number of frames, got {frames}")
    if side_cameras is None and view == "dashcam" and backend is None:
        side_cameras = p.side_cameras_m
    side_cameras = side_cameras or None
    conditions = check_conditions(p.collect_conditions if conditions is None else conditions)
    if workers > 1 or is_parts_dataset(out):
        return collect_parallel(out, frames, max(workers, 1), seed, mix, p, label_mode, view, scenario,
                                episode_seconds, progress, side_cameras, frame_encoding, conditions,
                                render_process)
    mix = parse_mix(mix)
    if render_process is None:
        render_process = os.name == "posix" and backend is None
    worlds = ConditionBackends({"vehicles_count": p.vehicles_count}, scenario or {}, conditions, view,
                               side_cameras, backend, "process" if render_process and view == "dashcam" else True)
    scenario = {"vehicles_count": p.vehicles_count, **(scenario or {})}
    backend = worlds.backend(0)
    recorder = (ProcessRecorder if render_process else DatasetRecorder)(
        out, backend.frame_shape, backend.name, backend.fps, flush_seconds=flush_seconds,
        extra={"label_mode": label_mode, "view": view, "scenario": scenario, "conditions": worlds.configs,
               "mix": mix, "driver": "expert", "side_cameras_m": side_cameras},
        frame_encoding=frame_encoding)
    observers = [recorder, SideCameraRecorder(recorder)] if side_cameras else [recorder]
    before = recorder.frames_recorded
    seeds = recorder.manifest["seeds"]
    next_seed = max(seed, max(seeds) + seed_stride) if seeds else seed
    driver = ExpertDriver(mix=mix, label_mode=label_mode, seed=next_seed)
    for k, n in recorder.manifest["counts"]["per_strategy"].items():     # resume keeps the mix on target
        if k in driver.frames:
            driver.frames[k] = n
    bar = ProgressBar(frames, initial=min(before, frames), disable=not progress)
    lanes = getattr(backend, "lanes_count", 1)
    episode = recorder.next_episode
    try:
        while recorder.frames_recorded < frames:
            backend = worlds.backend(episode)
            recorder.episode_tags = worlds.tags(episode)
            if hasattr(backend, "start_lane"):
                backend.start_lane = episode % lanes
            run_episode(backend, driver, [*observers, bar], seed=next_seed, episode=episode,
                        duration=episode_seconds or p.episode_seconds, on_failure="stop",
                        should_stop=lambda: recorder.frames_recorded >= frames)
            episode += 1
            next_seed += seed_stride
    finally:
        recorder.close()
        bar.close()
        worlds.close()
    m = recorder.manifest
    return CollectResult(str(out), m["counts"]["frames"], m["counts"]["frames"] - before, len(m["episodes"]),
                         m["collisions"], m["unintended_lane_departures"], dict(m["counts"]["per_strategy"]))


def check_conditions(names) -> tuple:
    """Condition names (a list or ``"course,dense traffic"``) checked against :data:`CONDITIONS`."""
    names = tuple(n.strip() for n in names.split(",")) if isinstance(names, str) else tuple(names)
    unknown = [n for n in names if n not in CONDITIONS]
    if unknown or not names:
        raise DatasetError(f"--conditions: unknown condition {unknown[0] if unknown else names!r}; "
                           f"expected names from: {', '.join(CONDITIONS)}")
    return names


class ConditionBackends:
    """One simulator per collection condition; episode ``k`` drives in condition ``k mod n``.
    A condition's settings override the preset's (``base``); the user's ``scenario`` overrides
    both. A given ``backend`` is the only world, used as it is."""

    def __init__(self, base: dict, scenario: dict, conditions: tuple, view: str, side_cameras, backend=None,
                 render=True):
        self.names, self.render = conditions, render
        self.configs = {} if backend is not None else {n: {**base, **CONDITIONS[n], **scenario} for n in conditions}
        self.shifts = (-float(side_cameras), float(side_cameras)) if side_cameras else ()
        self.view, self.given, self.made = view, backend, {}

    def name(self, episode: int) -> str:
        return self.names[episode % len(self.names)]

    def tags(self, episode: int) -> dict:
        """What the manifest notes about episode ``episode``: its condition."""
        return {} if self.given is not None else {"condition": self.name(episode)}

    def backend(self, episode: int):
        if self.given is not None:
            return self.given
        name = self.name(episode)
        if name not in self.made:
            self.made[name] = make_backend("highway", scenario=self.configs[name], view=self.view,
                                           side_cameras=self.shifts, render=self.render)
        return self.made[name]

    def close(self) -> None:
        for b in self.made.values():
            b.close()


# -- several simulator processes ---------------------------------------------------------------------
def is_parts_dataset(out) -> bool:
    """True for a folder written by :func:`collect_parallel` (its manifest lists worker folders)."""
    path = Path(out) / MANIFEST
    return path.is_file() and "parts" in json.loads(path.read_text())


def collect_parallel(out, frames: int, workers: int, seed: int, mix, preset, label_mode: str, view: str, scenario,
                     episode_seconds, progress: bool, side_cameras, frame_encoding=None,
                     conditions=None, render_process: bool | None = None) -> CollectResult:
    """N simulator processes record one dataset: worker ``k`` writes ``out/workers/wk`` (its own shards
    and manifest, so an interrupted worker loses at most its last second) on seeds ``seed + k``,
    ``seed + k + N``, ...; ``out/manifest.json`` lists the workers' folders, and every reader
    (``open_dataset``, ``train --data``) reads them as one dataset. Running again resumes each worker."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    root = Path(out)
    parts = _parts_manifest(root, workers)
    shares = [frames // workers + (1 if k < frames % workers else 0) for k in range(workers)]
    kw = dict(mix=mix, preset=preset, label_mode=label_mode, view=view, scenario=scenario,
              episode_seconds=episode_seconds, progress=False, side_cameras=side_cameras, seed_stride=workers,
              frame_encoding=frame_encoding, conditions=conditions,
              render_process=bool(render_process))     # the simulators keep the cores busy: in place unless asked
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        jobs = [pool.submit(collect, root / part, shares[k], seed + k, **kw) for k, part in enumerate(parts)]
        _watch(jobs, root, parts, frames, progress)
        results = [j.result() for j in jobs]
    return CollectResult(str(out), sum(r.frames for r in results), sum(r.new_frames for r in results),
                         sum(r.episodes for r in results), sum(r.collisions for r in results),
                         sum(r.lane_departures for r in results), _sum_counts(r.per_strategy for r in results))


def _parts_manifest(root: Path, workers: int) -> list[str]:
    """The worker folders of ``root``, written (atomically) the first time; another worker count
    than the dataset was started with is refused before anything is written."""
    parts = [f"workers/w{k}" for k in range(workers)]
    path = root / MANIFEST
    if path.is_file():
        old = json.loads(path.read_text())
        if "parts" not in old:
            raise DatasetError(f"{root}: holds a dataset recorded by one process; collect into it without "
                               "--workers, or choose another --out")
        if old["parts"] != parts:
            raise DatasetError(f"{root}: was collected with {len(old['parts'])} workers; pass --workers "
                               f"{len(old['parts'])} to resume it")
        return parts
    if root.exists() and any(root.iterdir()):
        raise DatasetError(f"{root}: folder is not empty and holds no dataset ({MANIFEST}); refusing to write into it")
    root.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, {"parts": parts, "workers": workers, "note": "a dataset in worker folders; read it "
                             "with open_dataset(this folder)"})
    return parts


def _watch(jobs, root: Path, parts: list, total: int, progress: bool) -> None:
    """One progress bar over all workers, fed by their manifests (no messages between processes)."""
    import time
    bar = tqdm(total=total, desc=f"collect ({len(parts)} workers)", unit="frame", disable=not progress)
    while not all(j.done() for j in jobs):
        counts = [_frames_in(root / p) for p in parts]
        bar.n = min(sum(counts), total)
        bar.set_postfix_str(" ".join(f"w{k} {n}" for k, n in enumerate(counts)), refresh=True)
        time.sleep(1.0)
    bar.n = min(sum(_frames_in(root / p) for p in parts), total)
    bar.close()


def _frames_in(folder: Path) -> int:
    try:
        return int(json.loads((folder / MANIFEST).read_text())["counts"]["frames"])
    except (OSError, ValueError, KeyError):
        return 0


def _sum_counts(counts) -> dict:
    total: dict = {}
    for c in counts:
        for k, n in c.items():
            total[k] = total.get(k, 0) + n
    return total
