"""highway-env backend, headless (notebook 01).

Frames are (66, 232, 3) RGB, top-down, 3 px per metre. By default the view is rotated so
the ego's heading points right (``view="heading"``): a measurement on this machine found
that with highway-env's world-aligned view (``view="world"``) the car's heading is invisible
and a cloned policy oscillates out of its lane under disturbance.

Throttle is a pedal, not an acceleration: ``a = 4 m/s^2 * t/60`` (t >= 0) or ``8 m/s^2 * t/60``
(t < 0, braking) minus aerodynamic drag ``0.0025 v^2``. A steady throttle therefore settles to
a steady speed (t = 23 gives about 25 m/s), as a game car does, which makes throttle learnable.

"Completely out of the lane" (the paper's failure) is ``|lateral offset| > (lane width + car
width) / 2`` from the centre of the lane the car is assigned to: the whole body is beyond the
marking. Collisions come from highway-env.
"""
from __future__ import annotations

import os
import tempfile

import cv2
import gymnasium as gym
import numpy as np

from ..controls import Controls
from ..scenario import ENV_ID, register
from .base import DrivingStatus, Observation

ENGINE_ACC, BRAKE_ACC, DRAG = 4.0, 8.0, 0.0025
VIEWS = ("heading", "world")
FRAME_SHAPE = (66, 232, 3)
PX_PER_M = 3.0
EGO_PIXEL = (65, 33)                 # (x, y) of the ego centre in the frame
RENDER_SCALE = 2                     # render at 6 px/m, then INTER_AREA down to 3 px/m


def pedal_acceleration(throttle: float, speed: float) -> float:
    """Longitudinal acceleration (m/s^2) of the course car for a throttle in paper units."""
    t = throttle / 60.0
    return (ENGINE_ACC * t if t >= 0 else BRAKE_ACC * t) - DRAG * speed * speed


def throttle_for_acceleration(acc: float, speed: float) -> float:
    """Inverse of :func:`pedal_acceleration`, clipped to -60..60 (what the expert presses)."""
    need = acc + DRAG * speed * speed
    t = need / ENGINE_ACC if need >= 0 else need / BRAKE_ACC
    return float(np.clip(t * 60.0, -60.0, 60.0))


class HighwayBackend:
    """The embedded default world. ``scenario`` overrides the env config (lanes, traffic,
    curves, duration); ``env_id`` may be ``highway-v0`` for the stock straight road."""

    name = "highway"
    frame_shape = FRAME_SHAPE

    def __init__(self, scenario: dict | None = None, view: str = "heading", env_id: str = ENV_ID,
                 render: bool = True):
        if view not in VIEWS:
            raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
        if os.environ.get("SDL_VIDEODRIVER") == "dummy":      # it makes every frame black
            del os.environ["SDL_VIDEODRIVER"]
        if not os.environ.get("XDG_RUNTIME_DIR"):               # silences SDL's warning on headless Linux
            os.environ["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="e2e-course-xdg-")
        register()
        self.view, self.env_id, self.rendering = view, env_id, render
        self.scenario = dict(scenario or {})
        config = {"action": {"type": "ContinuousAction", "steering_range": [-0.05, 0.05],
                             "acceleration_range": [-12.0, 6.0], "speed_range": [0.0, 40.0]},
                  "simulation_frequency": 15, "policy_frequency": 15, "scaling": PX_PER_M * RENDER_SCALE}
        if env_id != ENV_ID:
            config["duration"] = 10_000
        config.update(self.scenario)
        if config["policy_frequency"] != config["simulation_frequency"]:
            raise ValueError("policy_frequency must equal simulation_frequency (one label per frame)")
        h, w, _ = FRAME_SHAPE
        s = RENDER_SCALE
        behind, half = EGO_PIXEL[0] * s, (h // 2) * s
        if view == "heading":   # room for the crop rotated by up to +-35 deg around the ego
            config.update(screen_width=480, screen_height=460, centering_position=[150 / 480, 0.5])
        else:
            config.update(screen_width=w * s, screen_height=h * s, centering_position=[behind / (w * s), 0.5])
        self.env = gym.make(env_id, render_mode="rgb_array", config=config)
        self.u = self.env.unwrapped
        # The backend reads the simulator state, never the gym observation: skip building it
        # (highway-env's Kinematics observation goes through pandas, about 5 ms a step).
        space = self.u.observation_space
        blank = np.zeros(space.shape, space.dtype)
        self.u.observation_type.observe = lambda: blank
        self.fps = float(config["policy_frequency"])
        self.acc_range = config["action"]["acceleration_range"]
        self.steer_range = config["action"]["steering_range"][1]
        self._render_ego = np.array([config["centering_position"][0] * config["screen_width"],
                                     config["centering_position"][1] * config["screen_height"]])
        self._crop = (w * s, h * s, behind, half)
        self.lane_id = 0
        self.start_lane = self.scenario.get("initial_lane_id")   # None: drawn from the seed
        self.distance = 0.0

    # -- protocol -------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> Observation:
        self.u.config["initial_lane_id"] = self.start_lane
        self.env.reset(seed=seed)
        self.lane_id = self.u.vehicle.lane_index[2]
        self.distance = 0.0
        return self._observe()

    def step(self, controls: Controls) -> Observation:
        v = self.u.vehicle
        before = v.position.copy()
        self.env.step(self.action_for(controls))
        self.distance += float(np.linalg.norm(v.position - before))
        return self._observe()

    def intervene(self) -> Observation:
        """Put the ego back on its lane centre, aligned and uncrashed (a safety driver's takeover)."""
        v = self.u.vehicle
        index, lane, s = self._reference_lane()
        v.position = lane.position(s, 0)
        v.heading = lane.heading_at(s)
        v.crashed, v.impact = False, None
        v.speed = max(v.speed, 15.0)
        v.action = {"steering": 0.0, "acceleration": 0.0}
        self.u.road.vehicles = [o for o in self.u.road.vehicles
                                if o is v or np.linalg.norm(o.position - v.position) > 25]
        v.on_state_update()
        return self._observe()

    def spawn_vehicle_ahead(self, distance: float, speed: float) -> bool:
        """A slower car ``distance`` m ahead in the ego's lane (used by the expert's braking strategy)."""
        if not hasattr(self.u, "spawn_ahead"):
            return False
        return self.u.spawn_ahead(self.lane_id, distance, speed)

    def close(self) -> None:
        self.env.close()

    # -- conversions --------------------------------------------------------------------------
    def action_for(self, controls: Controls) -> np.ndarray:
        """Controls in paper units -> highway-env's normalised [acceleration, steering] action."""
        acc = pedal_acceleration(controls.throttle, self.u.vehicle.speed)
        lo, hi = self.acc_range
        return np.array([np.clip(2 * (acc - lo) / (hi - lo) - 1, -1, 1), controls.steering / 100.0],
                        dtype=np.float32)

    # -- state ------------------------------------------------------------------------------------
    def _reference_lane(self):
        """(index, lane, longitudinal) of the assigned lane at the ego's position."""
        v = self.u.vehicle
        a, b, _ = v.lane_index
        lanes = self.u.road.network.graph[a][b]
        lane_id = min(self.lane_id, len(lanes) - 1)
        lane = lanes[lane_id]
        return (a, b, lane_id), lane, lane.local_coordinates(v.position)[0]

    def status(self) -> DrivingStatus:
        v = self.u.vehicle
        index, lane, s = self._reference_lane()
        _, lateral = lane.local_coordinates(v.position)
        heading_error = (v.heading - lane.heading_at(s) + np.pi) % (2 * np.pi) - np.pi
        width = lane.width_at(s)
        out = abs(lateral) > (width + v.WIDTH) / 2 or not v.on_road
        front_gap = front_speed = None
        front = self._front_vehicle(index, lane, s)
        if front is not None:
            front_gap, front_speed = front
        curvature = 0.0
        if hasattr(lane, "radius"):
            curvature = lane.direction / lane.radius
        return DrivingStatus(time=float(self.u.time), speed=float(v.speed), distance=self.distance,
                             lateral_offset=float(lateral), heading_error=float(heading_error),
                             lane_index=int(index[2]), lane_width=float(width), collided=bool(v.crashed),
                             out_of_lane=bool(out), front_gap=front_gap, front_speed=front_speed,
                             curvature=float(curvature))

    def _front_vehicle(self, index, lane, s, horizon: float = 150.0):
        """Gap (m, bumper to bumper) and speed of the nearest vehicle ahead in the assigned lane."""
        v, net = self.u.vehicle, self.u.road.network
        if not hasattr(net, "station"):
            front, _ = self.u.road.neighbour_vehicles(v, index)
            if front is None:
                return None
            gap = lane.local_coordinates(front.position)[0] - s - v.LENGTH
            return (float(gap), float(front.speed)) if 0 <= gap + v.LENGTH <= horizon else None
        ego_s = net.station(index, s)
        best = None
        for o in self.u.road.vehicles:
            if o is v:
                continue
            k = net.segment_of(o.lane_index)
            a, b = net.segments[k]
            ref = net.graph[a][b][index[2]]
            os_, olat = ref.local_coordinates(o.position)
            if abs(olat) > (ref.width_at(os_) + o.WIDTH) / 2 - 0.3:     # not (partly) in our lane
                continue
            gap = net.station((a, b, index[2]), os_) - ego_s - (v.LENGTH + o.LENGTH) / 2
            if -v.LENGTH < gap < horizon and (best is None or gap < best[0]):
                best = (float(gap), float(o.speed))
        return best

    def _observe(self) -> Observation:
        status = self.status()
        done = bool(self.u._is_truncated()) if hasattr(self.u, "ego_station") else False
        return Observation(frame=self.render(), status=status, done=done)

    # -- camera -------------------------------------------------------------------------------------
    def render(self) -> np.ndarray:
        """The frame a camera above the car sees: (66, 232, 3) uint8 RGB (black with ``render=False``,
        for tests that only need the driving status)."""
        if not self.rendering:
            return np.zeros(FRAME_SHAPE, np.uint8)
        img = self.env.render()
        cw, ch, behind, half = self._crop
        if self.view == "heading":
            theta = self.u.vehicle.heading
            c, s = np.cos(theta), np.sin(theta)
            ex, ey = self._render_ego
            # output (u, v) -> source: ego + R(theta) @ (u - behind, v - half)
            m = np.array([[c, -s, ex - c * behind + s * half],
                          [s, c, ey - s * behind - c * half]], dtype=np.float64)
            if not img.flags.c_contiguous and img.transpose(1, 0, 2).flags.c_contiguous:
                img, m = img.transpose(1, 0, 2), m[::-1]   # pygame's array is transposed: warp it as stored (7x faster)
            img = cv2.warpAffine(img, np.ascontiguousarray(m), (cw, ch), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=(100, 100, 100))
        h, w, _ = FRAME_SHAPE
        return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
