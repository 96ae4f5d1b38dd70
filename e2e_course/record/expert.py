"""One process's share of an expert recording: worlds per condition, side cameras, the episode loop
(``e2e-course collect``; notebook 01).

:func:`record_share` drives the scripted expert through the episodes of one :class:`Share` and
writes them with a :class:`~e2e_course.record.recorder.DatasetRecorder`; ``collect`` runs it in its
own process or in each worker (:mod:`e2e_course.record.workers`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


from ..controls import STEERING_MAX, Controls
from ..drive.backends import make_backend
from ..drive.drivers.expert import WHEELBASE, ExpertDriver
from ..drive.loop import Observer, StopWhen, run_episode
from ..progress import progress_bar
from ..sim.env import STEERING_RANGE
from ..sim.scenarios import CONDITIONS
from .config import CollectConfig
from .recorder import DatasetRecorder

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
    ``side_camera``, into the same dataset as the centre camera. It counts the steps itself, so
    it may come before or after the recorder in the observer list."""

    def __init__(self, recorder: DatasetRecorder):
        self.recorder, self._step = recorder, 0

    def episode_start(self, summary, obs) -> None:
        self._step = 0

    def step(self, obs, decision, next_obs) -> None:
        s = obs.status
        for shift, frame in s.extra.get("side_frames", {}).items():
            lat = None if s.lateral_offset is None else s.lateral_offset + shift
            self.recorder.record(frame, side_camera_label(decision.target, shift, s.speed), s, "side_camera",
                                 decision.controls, lateral_offset=lat, step=self._step)
        self._step += 1


class ConditionBackends:
    """One simulator per collection condition; episode ``k`` drives in condition ``k mod n``.
    A condition's settings override the preset's (``base``); the user's ``scenario`` overrides
    both."""

    def __init__(self, base: dict, scenario: dict, conditions: tuple, view: str, side_cameras):
        self.names = conditions
        self.configs = {n: {**base, **CONDITIONS[n], **scenario} for n in conditions}
        self.shifts = (-float(side_cameras), float(side_cameras)) if side_cameras else ()
        self.view, self.made = view, {}

    def name(self, episode: int) -> str:
        return self.names[episode % len(self.names)]

    def tags(self, episode: int) -> dict:
        """What the manifest notes about episode ``episode``: its condition."""
        return {"condition": self.name(episode)}

    def backend(self, episode: int):
        name = self.name(episode)
        if name not in self.made:
            self.made[name] = make_backend("highway", scenario=self.configs[name], view=self.view,
                                           side_cameras=self.shifts)
        return self.made[name]

    def close(self) -> None:
        for b in self.made.values():
            b.close()


@dataclass(frozen=True)
class Share:
    """What one writer records: episodes ``first_episode, + stride, ...`` on seeds ``first_seed, +
    stride, ...`` until it has written ``frames`` frames; ``per_strategy``: the dataset's counts so
    far, which keep the expert's mix on target across a resume."""

    first_episode: int
    first_seed: int
    frames: int
    stride: int = 1
    per_strategy: dict = field(default_factory=dict)


class Progress(Observer):
    """Reports the frames a recorder holds (written and buffered) after every step to ``show(n)``."""

    def __init__(self, recorder: DatasetRecorder, show):
        self.recorder, self.show = recorder, show

    def step(self, obs, decision, next_obs) -> None:
        self.show(self.recorder.new_frames + len(self.recorder.buffer))


class ProgressBar:
    """A tqdm bar over the frames of a recording, fed with counts (``bar(n)``)."""

    def __init__(self, total: int, initial: int, desc: str = "collect", disable: bool = False):
        self.bar = progress_bar(total=total, initial=min(initial, total), desc=desc, unit="frame", disable=disable)
        self.initial = initial

    def __call__(self, new: int) -> None:
        self.bar.update(min(self.initial + new, self.bar.total) - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def settings(config: CollectConfig, worlds: ConditionBackends) -> dict:
    """What the manifest's settings say about an expert recording."""
    return {"label_mode": config.label_mode, "view": config.view,
            "scenario": {"vehicles_count": config.vehicles_count, **config.scenario}, "conditions": worlds.configs,
            "mix": config.mix, "driver": "expert", "side_cameras_m": config.side_cameras}


def record_share(root, config: CollectConfig, share: Share, should_stop, show=None) -> None:
    """Drive the expert through ``share``'s episodes into the dataset at ``root`` (whose writer lock
    the caller holds) until the share is written or ``should_stop()``; start lanes cycle with the
    episode number, so no lane dominates. ``show(n)`` hears the frames recorded so far."""
    worlds = ConditionBackends({"vehicles_count": config.vehicles_count}, config.scenario, config.conditions,
                               config.view, config.side_cameras)
    try:
        backend = worlds.backend(share.first_episode)
        recorder = DatasetRecorder(root, backend.frame_shape, backend.name, backend.fps,
                                   flush_seconds=config.flush_seconds, extra=settings(config, worlds),
                                   frame_encoding=config.frame_encoding, shared=True)
        recorder.frames_wanted = share.frames
        observers = [recorder, SideCameraRecorder(recorder)] if config.side_cameras else [recorder]
        if show is not None:
            observers.append(Progress(recorder, show))
        driver = ExpertDriver(mix=config.mix, label_mode=config.label_mode, seed=share.first_seed)
        for k, n in share.per_strategy.items():     # a resume keeps the mix on target
            if k in driver.frames:
                driver.frames[k] = n
        done = lambda: recorder.new_frames + len(recorder.buffer) >= share.frames or should_stop()
        episode, seed, lanes = share.first_episode, share.first_seed, getattr(backend, "lanes_count", 1)
        try:
            while not done():
                backend = worlds.backend(episode)
                recorder.episode_tags = worlds.tags(episode)
                if hasattr(backend, "start_lane"):
                    backend.start_lane = episode % lanes
                run_episode(backend, driver, [*observers, StopWhen(done)], seed=seed, episode=episode,
                            duration=config.episode_seconds, on_failure="stop")
                episode, seed = episode + share.stride, seed + share.stride
        finally:
            recorder.close()
    finally:
        worlds.close()
