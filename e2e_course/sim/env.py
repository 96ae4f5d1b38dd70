"""The course's driving task as a gymnasium env, ``e2e_course/Highway-v0`` (notebook 01).

Observation: the camera frame the course records, uint8 RGB of the view's shape.
Action: ``[steering, throttle]``, normalised to [-1, 1] by default (``steering / 100``,
``throttle / 60``: what the course's networks predict), or in the paper's units with
``action_units="paper"`` (steering -100..100, right positive; throttle -60..60, negative
brakes). Finite values outside the box are clipped (a stick pushed past its end); anything but
two finite numbers (NaN, None, a string, a dict, another shape) is refused with an
:class:`ActionError`.
Reward: metres driven this step, minus 100 when the car fails.
``terminated``: the car failed, i.e. hit a vehicle or went completely out of its lane
(``|lateral offset| > (lane width + car width) / 2`` from the assigned lane's centre, or off
the road); ``truncated``: after the scenario's ``duration`` (exactly ``duration *
simulation_frequency`` steps, rounded up) or at the end of the road.
``info``: ``speed`` (m/s) and ``failure_kind`` (None, a collision or a lane edge) at the top, for
wrappers such as stable-baselines3's ``Monitor(info_keywords=("speed",))``; ``info["status"]``:
the whole driving status (speed, lateral offset, heading error, lane, ...).

One frequency drives physics and policy: ``simulation_frequency`` (5-60 Hz, default 15) is both,
one action and one frame per physics step, and ``metadata["render_fps"]`` follows it (videos
play in real time). ``render_mode``: None (the default; frames come as observations),
``"rgb_array"`` (``render()`` returns the frame) or ``"human"`` (a pygame window, which needs a
display).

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
from highway_env.envs.highway_env import HighwayEnv
from highway_env.road.lane import CircularLane, SineLane, StraightLane

from ..controls import STEERING_MAX, THROTTLE_MAX
from ..errors import CourseError
from ..presets import DEFAULT_VIEW
from .road import CourseHighwayEnv
from .scenarios import check_scenario
from .views import TopDownView, ViewError, make_view

ENV_ID = "e2e_course/Highway-v0"
ROADS = ("course", "highway-v0")
ACTION_UNITS = ("normalized", "paper")
RENDER_MODES = ("human", "rgb_array")
ENGINE_ACC, BRAKE_ACC, DRAG = 4.0, 8.0, 0.0025
STEERING_RANGE = 0.05                # rad of wheel angle at full stick
FAILURE_REWARD = -100.0
SIM_CONFIG = {"action": {"type": "ContinuousAction", "steering_range": [-STEERING_RANGE, STEERING_RANGE],
                         "acceleration_range": [-12.0, 6.0], "speed_range": [0.0, 40.0]},
              "simulation_frequency": 15, "policy_frequency": 15}
VIEW_SETTINGS = ("lighting", "shadows")             # read by the view, not the simulator
LOOP_SETTINGS = ("control_hz", "latency_steps")     # read here, not by the simulator
WINDOW_MIN_WIDTH = 600                              # px: render_mode="human" scales small frames up to it


class EnvArgumentError(CourseError, ValueError):
    """An env argument that cannot work: an unknown road, action units or render mode, or a
    ``"human"`` window without a display."""


class ActionError(CourseError, ValueError):
    """An action that is not two finite numbers ``[steering, throttle]``."""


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
    """The highway-env simulator for ``road`` with the scenario's simulator settings;
    ``simulation_frequency`` sets the policy frequency too (one action per physics step)."""
    if road not in ROADS:
        raise EnvArgumentError(f"road must be one of {ROADS}, got {road!r}")
    config = {**SIM_CONFIG, **{k: v for k, v in scenario.items() if k not in VIEW_SETTINGS + LOOP_SETTINGS}}
    config["policy_frequency"] = config["simulation_frequency"]
    if road == "course":
        sim = CourseHighwayEnv(config=config, render_mode="rgb_array")
    else:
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


def check_arguments(render_mode, frames, action_units) -> None:
    """Refuse an env argument that cannot work, before the simulator is built."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise EnvArgumentError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
    if not isinstance(frames, bool):
        raise EnvArgumentError(f"frames must be True (camera frames) or False (black frames), got {frames!r}")
    if action_units not in ACTION_UNITS:
        raise EnvArgumentError(f"action_units must be one of {ACTION_UNITS}, got {action_units!r}")


def _describe(action, array: np.ndarray) -> str:
    if array.dtype.kind in "fiu":
        return f"shape {array.shape}"
    return "None" if action is None else f"{type(action).__name__} {action!r:.60}"


class Window:
    """The ``render_mode="human"`` window: a pygame display showing each frame, scaled up to at
    least :data:`WINDOW_MIN_WIDTH` px wide, at the env's real-time pace. SDL's windowless drivers
    (offscreen, dummy) count as no display unless ``SDL_VIDEODRIVER`` asks for one."""

    def __init__(self):
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        # a plain window surface: SDL's OpenGL one loads Mesa's LLVM, whose symbols crash the LLVM
        # inside triton when torch loads it later in the same process (creating an optimizer does)
        os.environ.setdefault("SDL_FRAMEBUFFER_ACCELERATION", "0")
        import pygame
        self.pygame, self.screen, self.clock = pygame, None, pygame.time.Clock()
        try:
            pygame.display.init()
            driver = pygame.display.get_driver()
        except pygame.error as e:
            raise EnvArgumentError(f"render_mode='human' needs a display ({e}); use render_mode='rgb_array'") from None
        if driver in ("offscreen", "dummy") and os.environ.get("SDL_VIDEODRIVER") != driver:
            pygame.display.quit()
            raise EnvArgumentError("render_mode='human' needs a display, and none was found (no DISPLAY or "
                                   "WAYLAND_DISPLAY); use render_mode='rgb_array'")

    def show(self, frame: np.ndarray, fps: int) -> None:
        scale = max(1, -(-WINDOW_MIN_WIDTH // frame.shape[1]))
        big = np.repeat(np.repeat(frame, scale, axis=0), scale, axis=1)
        if self.screen is None:
            self.screen = self.pygame.display.set_mode((big.shape[1], big.shape[0]))
            self.pygame.display.set_caption(ENV_ID)
        self.pygame.surfarray.blit_array(self.screen, big.swapaxes(0, 1))
        self.pygame.display.flip()
        self.pygame.event.pump()
        self.clock.tick(fps)

    def close(self) -> None:
        if self.screen is not None:
            self.pygame.display.quit()
            self.screen = None


class CourseEnv(gym.Env):
    """The course's task (see the module docstring). ``scenario``: settings checked by
    :func:`~e2e_course.sim.scenarios.check_scenario`; ``view``: see :mod:`e2e_course.sim.views`;
    ``frames=False`` returns black frames (for tests that only need the status)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": SIM_CONFIG["simulation_frequency"]}

    def __init__(self, scenario: dict | None = None, view: str = DEFAULT_VIEW, road: str = "course",
                 render_mode: str | None = None, frames: bool = True, action_units: str = "normalized",
                 side_cameras: tuple = ()):
        check_arguments(render_mode, frames, action_units)
        _headless_sdl()
        self.window = Window() if render_mode == "human" else None
        self.scenario = check_scenario(scenario)
        self.sim = make_sim(road, self.scenario)
        self.view_name, self.road, self.frames, self.render_mode = view, road, frames, render_mode
        self.view = make_view(view, self.sim, self.scenario)
        self.side_cameras = tuple(float(d) for d in side_cameras)
        if self.side_cameras and view != "dashcam":
            raise ViewError(f"side cameras need the dashcam view, not {view!r}")
        frequency = int(self.sim.config["simulation_frequency"])
        self.fps = float(frequency)
        self.metadata = {**type(self).metadata, "render_fps": frequency}
        # whole steps, not simulated seconds: the simulator's clock adds 1/15 s in floating point
        self.max_steps = math.ceil(round(self.sim.config["duration"] * frequency, 6))
        self.sim.config["duration"] = math.inf          # the simulator then truncates only at the road's end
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
        frame = self.frame()
        if self.window:
            self.window.show(frame, self.metadata["render_fps"])
        return frame, self._info()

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
        frame = self.frame()
        if self.window:
            self.window.show(frame, self.metadata["render_fps"])
        return frame, reward, failed, self._truncated(), info

    def render(self):
        """``"rgb_array"``: the frame of this instant; ``"human"``: the window already shows it
        (drawn at every step), None; None: gymnasium warns and returns None."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None: pass render_mode='rgb_array' to gym.make")
            return None
        return self.frame() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self.window:
            self.window.close()
        if hasattr(self.view, "close"):
            self.view.close()
        self.sim.close()

    # -- actions ------------------------------------------------------------------------------
    def _checked(self, action) -> np.ndarray:
        try:
            a = np.asarray(action)
        except ValueError:                                   # ragged nesting
            a = np.asarray(action, dtype=object)
        if a.shape != (2,) or a.dtype.kind not in "fiu":
            raise ActionError(f"action must be [steering, throttle], two numbers, got {_describe(action, a)}")
        a = a.astype(np.float32, copy=False)
        if not np.isfinite(a).all():
            raise ActionError(f"action must be finite [steering, throttle], got {a.tolist()}")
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
        status = self.status()
        info = {"speed": status["speed"], "failure_kind": status["failure_kind"], "status": status, **extra}
        if self.side_cameras and self.frames:       # the same instant, cameras moved sideways
            info["side_frames"] = {d: self.view.render(shift_m=d) for d in self.side_cameras}
        return info

    def topdown(self) -> np.ndarray:
        """The heading-aligned top-down map of this instant (videos show it beside the dashcam)."""
        if getattr(self, "_topdown", None) is None:
            self._topdown = self.view if self.view_name == "heading" else TopDownView(self.sim, "heading")
        return self._topdown.render()

    def frame(self) -> np.ndarray:
        """The observation of this instant (whatever the render mode)."""
        if not self.frames:
            return np.zeros(self.view.frame_shape, np.uint8)
        return self.view.render()

    def _truncated(self) -> bool:
        if self.steps >= self.max_steps:
            return True
        return isinstance(self.sim, CourseHighwayEnv) and bool(self.sim._is_truncated())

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
        return self.frame()

    def spawn_vehicle_ahead(self, distance: float, speed: float) -> bool:
        """A slower car ``distance`` m ahead in the ego's lane (the expert's braking strategy)."""
        if not hasattr(self.sim, "spawn_ahead"):
            return False
        return self.sim.spawn_ahead(self.lane_id, distance, speed)
