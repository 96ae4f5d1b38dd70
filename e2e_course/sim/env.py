"""The course's driving task as a gymnasium env, ``e2e_course/Highway-v0`` (notebook 01).

Observation: the camera frame the course records, uint8 RGB of the view's shape.
Action: ``[steering, throttle]``, normalised to [-1, 1] by default (``steering / 100``,
``throttle / 60``: what the course's networks predict), or in the paper's units with
``action_units="paper"`` (steering -100..100, right positive; throttle -60..60, negative
brakes). Finite values outside the box are clipped (a stick pushed past its end); NaN is
refused with a ``ValueError``.
Reward: metres driven this step, minus 100 when the car fails.
``terminated``: the car failed, i.e. hit a vehicle or went completely out of its lane
(``|lateral offset| > (lane width + car width) / 2`` from the assigned lane's centre, or off
the road); ``truncated``: the scenario's ``duration`` or the end of the road.
``info["status"]``: the driving status (speed, lateral offset, heading error, lane, ...).

Throttle is a pedal, not an acceleration: ``a = 4 m/s^2 * t/60`` (t >= 0) or ``8 m/s^2 * t/60``
(t < 0, braking) minus aerodynamic drag ``0.0025 v^2``, so a steady throttle settles to a
steady speed (t = 23 gives about 25 m/s), as a game car does.

The simulator inside is highway-env (:class:`~e2e_course.sim.road.CourseHighwayEnv`, or the stock
``highway-v0`` road with ``road="highway-v0"``).
"""
from __future__ import annotations

import math
import os
import tempfile

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from highway_env.road.lane import CircularLane, SineLane, StraightLane

from ..controls import STEERING_MAX, THROTTLE_MAX
from ..presets import DEFAULT_VIEW
from .road import CourseHighwayEnv
from .scenarios import check_scenario
from .views import ViewError, make_view

ENV_ID = "e2e_course/Highway-v0"
ROADS = ("course", "highway-v0")
ACTION_UNITS = ("normalized", "paper")
ENGINE_ACC, BRAKE_ACC, DRAG = 4.0, 8.0, 0.0025
STEERING_RANGE = 0.05                # rad of wheel angle at full stick
FAILURE_REWARD = -100.0
SIM_CONFIG = {"action": {"type": "ContinuousAction", "steering_range": [-STEERING_RANGE, STEERING_RANGE],
                         "acceleration_range": [-12.0, 6.0], "speed_range": [0.0, 40.0]},
              "simulation_frequency": 15, "policy_frequency": 15}
VIEW_SETTINGS = ("lighting", "shadows")             # read by the view, not the simulator
LOOP_SETTINGS = ("control_hz", "latency_steps")     # read here, not by the simulator


def lane_coordinates(lane, position) -> tuple[float, float]:
    """``lane.local_coordinates(position)`` in plain floats for highway-env's straight, sine and
    circular lanes: its formulas, several times faster than its numpy on one point (the status
    checks every car against the assigned lane at every step); other lanes: its own method."""
    kind = type(lane)
    x, y = position.tolist()
    if kind is StraightLane or kind is SineLane:
        (sx, sy), (ux, uy), (lx, ly) = lane.start.tolist(), lane.direction.tolist(), lane.direction_lateral.tolist()
        dx, dy = x - sx, y - sy
        longitudinal, lateral = dx * ux + dy * uy, dx * lx + dy * ly
        if kind is SineLane:
            lateral -= lane.amplitude * math.sin(lane.pulsation * longitudinal + lane.phase)
        return longitudinal, lateral
    if kind is CircularLane:
        cx, cy = lane.center.tolist()
        dx, dy = x - cx, y - cy
        start = lane.start_phase
        phi = start + ((math.atan2(dy, dx) - start + math.pi) % (2 * math.pi) - math.pi)
        return lane.direction * (phi - start) * lane.radius, lane.direction * (lane.radius - math.hypot(dx, dy))
    return lane.local_coordinates(position)


def pedal_acceleration(throttle: float, speed: float) -> float:
    """Longitudinal acceleration (m/s^2) of the course car for a throttle in paper units."""
    t = throttle / THROTTLE_MAX
    return (ENGINE_ACC * t if t >= 0 else BRAKE_ACC * t) - DRAG * speed * speed


def throttle_for_acceleration(acc: float, speed: float) -> float:
    """Inverse of :func:`pedal_acceleration`, clipped to -60..60 (what the expert presses)."""
    need = acc + DRAG * speed * speed
    t = need / ENGINE_ACC if need >= 0 else need / BRAKE_ACC
    return float(np.clip(t * THROTTLE_MAX, -THROTTLE_MAX, THROTTLE_MAX))


def _headless_sdl() -> None:
    if os.environ.get("SDL_VIDEODRIVER") == "dummy":      # it makes highway-env's renders black
        del os.environ["SDL_VIDEODRIVER"]
    if not os.environ.get("XDG_RUNTIME_DIR"):               # silences SDL's warning on headless Linux
        os.environ["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="e2e-course-xdg-")


def make_sim(road: str, scenario: dict):
    """The highway-env simulator for ``road`` with the scenario's simulator settings."""
    if road not in ROADS:
        raise ValueError(f"road must be one of {ROADS}, got {road!r}")
    config = {**SIM_CONFIG, **{k: v for k, v in scenario.items() if k not in VIEW_SETTINGS + LOOP_SETTINGS}}
    if road == "course":
        sim = CourseHighwayEnv(config=config, render_mode="rgb_array")
    else:
        from highway_env.envs.highway_env import HighwayEnv
        allowed = set(HighwayEnv.default_config())
        config = {k: v for k, v in config.items() if k in allowed}
        sim = HighwayEnv(config={"duration": 10_000, **config}, render_mode="rgb_array")
    skip_observation(sim)
    return sim


def skip_observation(sim) -> None:
    """The env reads the simulator's state, never its own observation: skip building it
    (highway-env's Kinematics observation goes through pandas, about 5 ms a step). The
    simulator makes a new observation object at every reset, so call this after each."""
    blank = np.zeros(sim.observation_space.shape, sim.observation_space.dtype)
    sim.observation_type.observe = lambda: blank


class CourseEnv(gym.Env):
    """The course's task (see the module docstring). ``scenario``: settings checked by
    :func:`~e2e_course.sim.scenarios.check_scenario`; ``view``: see :mod:`e2e_course.sim.views`;
    ``frames=False`` returns black frames (for tests that only need the status);
    ``frames="process"`` draws dashcam frames in a second process and returns them pending
    (:mod:`e2e_course.sim.render_process`; ``collect(render_process=True)``)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, scenario: dict | None = None, view: str = DEFAULT_VIEW, road: str = "course",
                 render_mode: str | None = "rgb_array", frames: bool = True, action_units: str = "normalized",
                 side_cameras: tuple = ()):
        if action_units not in ACTION_UNITS:
            raise ValueError(f"action_units must be one of {ACTION_UNITS}, got {action_units!r}")
        _headless_sdl()
        self.scenario = check_scenario(scenario)
        self.sim = make_sim(road, self.scenario)
        self.view_name, self.road, self.frames, self.render_mode = view, road, frames, render_mode
        self.view = make_view(view, self.sim, self.scenario, in_process=frames == "process")
        self.side_cameras = tuple(float(d) for d in side_cameras)
        if self.side_cameras and view != "dashcam":
            raise ViewError(f"side cameras need the dashcam view, not {view!r}")
        self.fps = float(self.sim.config["policy_frequency"])
        hz = self.scenario.get("control_hz")
        self.control_period = max(1, int(round(self.fps / hz))) if hz else 1
        self.latency = int(self.scenario.get("latency_steps", 0))
        self.observation_space = spaces.Box(0, 255, self.view.frame_shape, np.uint8)
        self.scale = np.array([STEERING_MAX, THROTTLE_MAX] if action_units == "paper" else [1.0, 1.0], np.float32)
        self.action_space = spaces.Box(-self.scale, self.scale)
        self._to_paper = np.array([STEERING_MAX, THROTTLE_MAX], np.float32) / self.scale      # action -> paper units
        self.lane_id, self.start_lane, self.distance, self.steps = 0, self.scenario.get("initial_lane_id"), 0.0, 0
        self.applied = np.zeros(2, np.float32)
        self._commands: list = []

    @property
    def lanes_count(self) -> int:
        return int(self.sim.config["lanes_count"])

    # -- gymnasium API --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.sim.config["initial_lane_id"] = (options or {}).get("initial_lane_id", self.start_lane)
        self.sim.reset(seed=seed)
        skip_observation(self.sim)
        self.view.reset(seed)
        self.lane_id = self.sim.vehicle.lane_index[2]
        self.distance, self.steps = 0.0, 0
        self.applied, self._commands = np.zeros(2, np.float32), []
        return self._frame(), self._info()

    def step(self, action):
        command = self._checked(action)
        applied = self._lagged(command)
        v = self.sim.vehicle
        before = v.position.copy()
        self.sim.step(self._sim_action(applied))
        moved = float(np.linalg.norm(v.position - before))
        self.distance += moved
        self.steps += 1
        info = self._info(applied=applied.tolist())
        failed = info["status"]["collided"] or info["status"]["out_of_lane"]
        reward = moved + (FAILURE_REWARD if failed else 0.0)
        return self._frame(), reward, failed, self._truncated(), info

    def render(self):
        return self._frame()

    def close(self) -> None:
        if hasattr(self.view, "close"):
            self.view.close()
        self.sim.close()

    # -- actions ------------------------------------------------------------------------------
    def _checked(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        if a.shape != (2,):
            raise ValueError(f"action must be [steering, throttle], got shape {np.shape(action)}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite [steering, throttle], got {a.tolist()}")
        a = np.minimum(np.maximum(a, self.action_space.low), self.action_space.high)   # np.clip, a third the cost
        return a * self._to_paper

    def _lagged(self, command: np.ndarray) -> np.ndarray:
        """The command that reaches the car this step: taken every ``control_period`` steps and
        applied ``latency_steps`` later (the paper's loop ran at 5-10 FPS behind the game)."""
        if self.steps % self.control_period == 0:
            self._commands.append((self.steps, command))
        due = [c for k, c in self._commands if k + self.latency <= self.steps]
        if due:
            self.applied = due[-1]
            self._commands = [(k, c) for k, c in self._commands if k + self.latency > self.steps]
        return self.applied

    def _sim_action(self, command: np.ndarray) -> np.ndarray:
        """Paper units -> highway-env's normalised [acceleration, steering]."""
        acc = pedal_acceleration(float(command[1]), self.sim.vehicle.speed)
        lo, hi = self.sim.config["action"]["acceleration_range"]
        return np.array([min(max(2 * (acc - lo) / (hi - lo) - 1, -1.0), 1.0), command[0] / STEERING_MAX], np.float32)

    # -- state --------------------------------------------------------------------------------
    def _info(self, **extra) -> dict:
        info = {"status": self.status(), **extra}
        if self.side_cameras and self.frames:       # the same instant, cameras moved sideways
            info["side_frames"] = {d: self.view.render(shift_m=d) for d in self.side_cameras}
        return info

    def topdown(self) -> np.ndarray:
        """The heading-aligned top-down map of this instant (videos show it beside the dashcam)."""
        if getattr(self, "_topdown", None) is None:
            from .views import TopDownView
            self._topdown = self.view if self.view_name == "heading" else TopDownView(self.sim, "heading")
        return self._topdown.render()

    def _frame(self) -> np.ndarray:
        if not self.frames:
            return np.zeros(self.view.frame_shape, np.uint8)
        return self.view.render()

    def _truncated(self) -> bool:
        if isinstance(self.sim, CourseHighwayEnv):
            return bool(self.sim._is_truncated())
        return bool(self.sim.time >= self.sim.config["duration"])

    def reference_lane(self):
        """(index, lane, longitudinal) of the assigned lane at the ego's position."""
        return self._reference()[:3]

    def _reference(self):
        """(index, lane, longitudinal, lateral): the assigned lane and the ego's coordinates on it."""
        v = self.sim.vehicle
        a, b, _ = v.lane_index
        lanes = self.sim.road.network.graph[a][b]
        lane_id = min(self.lane_id, len(lanes) - 1)
        lane = lanes[lane_id]
        return ((a, b, lane_id), lane, *lane.local_coordinates(v.position))

    def status(self) -> dict:
        """The driving status as a dict (the fields of :class:`~e2e_course.drive.backends.base.DrivingStatus`)."""
        v = self.sim.vehicle
        index, lane, s, lateral = self._reference()
        heading_error = (v.heading - lane.heading_at(s) + np.pi) % (2 * np.pi) - np.pi
        width = lane.width_at(s)
        front = self._front_vehicle(index, lane, s)
        out_of_lane = bool(abs(lateral) > (width + v.WIDTH) / 2 or not v.on_road)
        return {"time": float(self.sim.time), "speed": float(v.speed), "distance": self.distance,
                "lateral_offset": float(lateral), "heading_error": float(heading_error),
                "lane_index": int(index[2]), "lane_width": float(width), "collided": bool(v.crashed),
                "out_of_lane": out_of_lane, "failure_kind": self._failure_kind(v, lateral, out_of_lane),
                "front_gap": None if front is None else front[0], "front_speed": None if front is None else front[1],
                "curvature": self._curvature_ahead(index, s, v.speed)}

    def _failure_kind(self, v, lateral: float, out_of_lane: bool) -> str | None:
        """What went wrong this step: a collision (rear-end, hit from behind, side) or leaving
        the lane over its left or right edge."""
        if v.crashed:
            others = [o for o in self.sim.road.vehicles if o is not v]
            if not others:
                return "collision"
            o = min(others, key=lambda o: np.linalg.norm(o.position - v.position))
            d = o.position - v.position
            ahead = d[0] * np.cos(v.heading) + d[1] * np.sin(v.heading)
            across = -d[0] * np.sin(v.heading) + d[1] * np.cos(v.heading)
            if abs(across) < 0.75 * (v.WIDTH + o.WIDTH) / 2:
                return "rear-end" if ahead > 0 else "hit from behind"
            return "side collision"
        if out_of_lane:
            return "right edge" if lateral > 0 else "left edge"
        return None

    def _curvature_ahead(self, index, s: float, speed: float, preview_s: float = 0.4) -> float:
        """1/m (+ = turning right) of the assigned lane ``preview_s`` ahead of the car: where the
        expert's wheels will be when a steering change has taken effect."""
        net = self.sim.road.network
        if hasattr(net, "station"):
            _, lane, _ = net.lane_at_station(net.station(index, s) + speed * preview_s, index[2])
        else:
            lane = net.get_lane(index)
        return float(lane.direction / lane.radius) if hasattr(lane, "radius") else 0.0

    def _front_vehicle(self, index, lane, s, horizon: float = 150.0):
        """Gap (m, bumper to bumper) and speed of the nearest vehicle ahead in the assigned lane."""
        v, net = self.sim.vehicle, self.sim.road.network
        if not hasattr(net, "station"):
            front, _ = self.sim.road.neighbour_vehicles(v, index)
            if front is None:
                return None
            gap = lane.local_coordinates(front.position)[0] - s - v.LENGTH
            return (float(gap), float(front.speed)) if 0 <= gap + v.LENGTH <= horizon else None
        ego_s, best = net.station(index, s), None
        (px, py), reach = v.position.tolist(), (1.2 * horizon + 20.0) ** 2    # arcs: stations rescaled by < 1.2
        for o in self.sim.road.vehicles:
            if o is v:
                continue
            ox, oy = o.position.tolist()
            if (ox - px) ** 2 + (oy - py) ** 2 > reach:        # too far to be within the horizon along the road
                continue
            a, b = net.segments[net.segment_of(o.lane_index)]
            ref = net.graph[a][b][index[2]]
            os_, olat = lane_coordinates(ref, o.position)
            if abs(olat) > (ref.width_at(os_) + o.WIDTH) / 2 - 0.3:     # not (partly) in our lane
                continue
            gap = net.station((a, b, index[2]), os_) - ego_s - (v.LENGTH + o.LENGTH) / 2
            if -v.LENGTH < gap < horizon and (best is None or gap < best[0]):
                best = (float(gap), float(o.speed))
        return best

    # -- a safety driver's hands and the expert's braking strategy -----------------------------
    def put_back_on_lane(self):
        """Put the ego back on its lane centre, aligned and uncrashed (a safety driver's takeover);
        returns the new observation."""
        v = self.sim.vehicle
        _, lane, s = self.reference_lane()
        v.position = lane.position(s, 0)
        v.heading = lane.heading_at(s)
        v.crashed, v.impact = False, None
        v.speed = max(v.speed, 15.0)
        v.action = {"steering": 0.0, "acceleration": 0.0}
        self.sim.road.vehicles = [o for o in self.sim.road.vehicles
                                  if o is v or np.linalg.norm(o.position - v.position) > 25]
        v.on_state_update()
        return self._frame()

    def spawn_vehicle_ahead(self, distance: float, speed: float) -> bool:
        """A slower car ``distance`` m ahead in the ego's lane (the expert's braking strategy)."""
        if not hasattr(self.sim, "spawn_ahead"):
            return False
        return self.sim.spawn_ahead(self.lane_id, distance, speed)
