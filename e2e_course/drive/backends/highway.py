"""highway-env backend, headless (notebook 01): the course's gym env behind the backend protocol.

The world itself is the registered env ``e2e_course/Highway-v0`` (:mod:`e2e_course.sim.env`): its
observation is the frame, its ``info["status"]`` the driving status. This adapter turns
:class:`~e2e_course.controls.Controls` into its actions and its steps into
:class:`~e2e_course.drive.backends.base.Observation`\\ s, and lends the expert and the evaluation a
safety driver's hands (``intervene``) and the braking strategy's slower car ahead.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from ...controls import Controls
from ...presets import DEFAULT_VIEW
from ...sim.env import ENV_ID
from .base import DrivingStatus, Observation


class HighwayBackend:
    """The embedded default world. ``scenario``: settings of
    :data:`~e2e_course.sim.scenarios.SETTINGS` (lanes, traffic, curves, duration, lag, lighting);
    ``road="highway-v0"`` for highway-env's stock straight road; ``frames=False`` for black frames (a status-only drive, fast)."""

    name = "highway"

    def __init__(self, scenario: dict | None = None, view: str = DEFAULT_VIEW, road: str = "course",
                 frames: bool = True, side_cameras: tuple = ()):
        self.env = gym.make(ENV_ID, scenario=scenario, view=view, road=road, frames=frames,
                            action_units="paper", side_cameras=side_cameras, disable_env_checker=True)
        self.task = self.env.unwrapped
        self.view, self.scenario = view, self.task.scenario
        self.frame_shape = tuple(self.task.observation_space.shape)
        self.fps = self.task.fps

    @property
    def sim(self):
        """The highway-env simulator inside (road, vehicles, config)."""
        return self.task.sim

    @property
    def lanes_count(self) -> int:
        return self.task.lanes_count

    @property
    def start_lane(self):
        return self.task.start_lane

    @start_lane.setter
    def start_lane(self, lane):
        self.task.start_lane = lane

    # -- protocol -------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> Observation:
        frame, info = self.env.reset(seed=seed)
        return Observation(frame, self._status(info), done=False)

    def step(self, controls: Controls) -> Observation:
        frame, _, _, truncated, info = self.env.step(self.action_for(controls))
        return Observation(frame, self._status(info), done=bool(truncated))

    @staticmethod
    def _status(info: dict) -> DrivingStatus:
        """The status; side-camera frames of the same instant ride along in ``extra``."""
        extra = {"side_frames": info["side_frames"]} if "side_frames" in info else {}
        return DrivingStatus(**info["status"], extra=extra)

    def intervene(self) -> Observation:
        """Put the ego back on its lane centre, aligned and uncrashed (a safety driver's takeover)."""
        frame = self.task.put_back_on_lane()
        return Observation(frame, self.status())

    def spawn_vehicle_ahead(self, distance: float, speed: float) -> bool:
        """A slower car ``distance`` m ahead in the ego's lane (used by the expert's braking strategy)."""
        return self.task.spawn_vehicle_ahead(distance, speed)

    def status(self) -> DrivingStatus:
        return DrivingStatus(**self.task.status())

    def render(self) -> np.ndarray:
        return self.task.frame()

    def topdown(self) -> np.ndarray:
        """The top-down map of this instant, rotated with the car (for video insets)."""
        return self.task.topdown()

    def close(self) -> None:
        self.env.close()

    @staticmethod
    def action_for(controls: Controls) -> np.ndarray:
        """Controls -> the env's action, ``[steering, throttle]`` in paper units."""
        return np.array([controls.steering, controls.throttle], np.float32)
