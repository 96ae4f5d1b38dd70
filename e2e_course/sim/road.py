"""The course's road and traffic: a long curved multi-lane highway with IDM/MOBIL traffic
(notebook 01).

:class:`CourseHighwayEnv` is the simulator inside the course's gym env
(:mod:`e2e_course.sim.env`). The road is a chain of straight segments and left/right arcs of
highway radii (600-900 m by default); heading stays within +-25 deg of the x axis, which keeps
a cheap spatial index for lane look-ups. Traffic is kept alive around the ego: vehicles far
behind or ahead are removed and new ones appear out of sight ahead (mostly slower, so the ego
catches up and must brake) and behind (faster, overtaking), so a drive of many minutes stays
in traffic. Every user-facing setting is listed, with its type and range, in
:data:`~e2e_course.sim.scenarios.SETTINGS`.
"""
from __future__ import annotations

import bisect

import numpy as np
from highway_env import utils
from highway_env.envs.highway_env import HighwayEnv
from highway_env.road.lane import CircularLane, LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.objects import Landmark

from .scenarios import SIMULATION_HZ

# One cycle of the course: ("S", length m) or ("R"/"L", radius m, turn deg). Heading stays in +-25 deg.
COURSE_CYCLE = (("S", 500), ("R", 700, 25), ("S", 300), ("L", 800, 50), ("S", 400),
                ("R", 600, 50), ("S", 300), ("L", 900, 25))


class CourseRoadNetwork(RoadNetwork):
    """A chain of segments s0 -> s1 -> ... with a spatial index on x for lane look-ups.

    highway-env scans every lane of the network for every vehicle at every simulation
    step; with a 17 km course (160 lanes) that dominates the run time, so only the
    segments whose x-range covers the position are searched.
    """

    def __init__(self):
        super().__init__()
        self.segments: list[tuple[str, str]] = []
        self.x_ranges: list[tuple[float, float]] = []
        self.stations: list[float] = [0.0]       # course distance (lane 0) at each segment start

    def add_segment(self, lanes: list, x0: float, x1: float) -> None:
        a, b = f"s{len(self.segments)}", f"s{len(self.segments) + 1}"
        for lane in lanes:
            self.add_lane(a, b, lane)
        self.segments.append((a, b))
        self.x_ranges.append((min(x0, x1), max(x0, x1)))
        self.stations.append(self.stations[-1] + lanes[0].length)

    @property
    def length(self) -> float:
        return self.stations[-1]

    def candidate_segments(self, x: float, margin: float = 25.0) -> list[int]:
        return [k for k, (lo, hi) in enumerate(self.x_ranges) if lo - margin <= x <= hi + margin]

    def get_closest_lane_index(self, position, heading=None):
        best, best_d = None, np.inf
        for k in self.candidate_segments(float(position[0])):
            a, b = self.segments[k]
            for i, lane in enumerate(self.graph[a][b]):
                d = lane.distance_with_heading(position, heading)
                if d < best_d:
                    best, best_d = (a, b, i), d
        return best if best is not None else super().get_closest_lane_index(position, heading)

    def segment_of(self, lane_index) -> int:
        return int(lane_index[0][1:])

    def station(self, lane_index, longitudinal: float) -> float:
        """Course distance of a point given in a lane's own coordinates (arcs rescaled to lane 0)."""
        k = self.segment_of(lane_index)
        a, b = self.segments[k]
        ref, lane = self.graph[a][b][0], self.graph[a][b][lane_index[2]]
        return self.stations[k] + longitudinal * ref.length / lane.length

    def lane_at_station(self, station: float, lane_id: int):
        """(lane_index, lane, longitudinal) of lane ``lane_id`` at course distance ``station``."""
        k = min(max(bisect.bisect_right(self.stations, station) - 1, 0), len(self.segments) - 1)
        a, b = self.segments[k]
        ref, lane = self.graph[a][b][0], self.graph[a][b][lane_id]
        return (a, b, lane_id), lane, (station - self.stations[k]) * lane.length / ref.length


def course_plan(cycles: int = 5, lead_in: float = 300.0, curves: bool = True, radius_scale: float = 1.0,
                s_bends: bool = False) -> list:
    """The pieces of the course: a lead-in straight then ``cycles`` repetitions of COURSE_CYCLE,
    radii scaled by ``radius_scale``; ``s_bends`` replaces each cycle's first straight by a
    left-right-left S-bend (heading back to where it was, so it stays within +-25 deg)."""
    cycle = list(COURSE_CYCLE)
    if s_bends:
        r = 700.0
        cycle = [("S", 80), ("L", r, 20), ("S", 40), ("R", r, 40), ("S", 40), ("L", r, 20), ("S", 80)] + cycle[1:]
    plan = [("S", lead_in)] + cycle * cycles
    if not curves:
        return [("S", sum(_piece_length(piece) for piece in plan))]
    return [p if p[0] == "S" else (p[0], p[1] * radius_scale, p[2]) for p in plan]


class CourseRoad(Road):
    """highway-env's Road, with the nearest vehicles ahead and behind looked up among the cars near
    the lane's segment only. highway-env scans every vehicle for every vehicle at every step; a
    car outside the segment's x-range (plus 25 m) can never be on the lane, so leaving it out
    gives the same answer (a test compares both) at a fraction of the cost."""

    def neighbour_vehicles(self, vehicle, lane_index=None):
        net = self.network
        lane_index = lane_index or vehicle.lane_index
        if not lane_index or self.neighbour_vehicles_connected_lanes or not hasattr(net, "segment_of"):
            return super().neighbour_vehicles(vehicle, lane_index)
        lo, hi = net.x_ranges[net.segment_of(lane_index)]
        lane = net.get_lane(lane_index)
        s = lane.local_coordinates(vehicle.position)[0]
        s_front = s_rear = v_front = v_rear = None
        for v in self.vehicles + self.objects:
            if v is vehicle or not lo - 25.0 <= v.position[0] <= hi + 25.0 or isinstance(v, Landmark):
                continue
            s_v, lat_v = lane.local_coordinates(v.position)
            if not lane.on_lane(v.position, s_v, lat_v, margin=1):
                continue
            if s <= s_v and (s_front is None or s_v <= s_front):
                s_front, v_front = s_v, v
            if s_v < s and (s_rear is None or s_v > s_rear):
                s_rear, v_rear = s_v, v
        return v_front, v_rear


def build_course(lanes: int = 4, cycles: int = 5, lane_width: float = 4.0, lead_in: float = 300.0,
                 curves: bool = True, speed_limit: float = 30.0, radius_scale: float = 1.0,
                 s_bends: bool = False) -> CourseRoadNetwork:
    """The course road of :func:`course_plan`, ``lanes`` lanes of ``lane_width`` m."""
    def line_types(c):
        s, n = LineType.STRIPED, LineType.NONE
        return [[c, c]] if lanes == 1 else [[c, s]] + [[n, s]] * (lanes - 2) + [[n, c]]
    # CONTINUOUS_LINE draws one straight segment per lane: right for straights, wrong for arcs,
    # where CONTINUOUS (drawn as many short pieces) follows the curve.
    straight_lines, arc_lines = line_types(LineType.CONTINUOUS_LINE), line_types(LineType.CONTINUOUS)
    net = CourseRoadNetwork()
    p, heading = np.zeros(2), 0.0
    for piece in course_plan(cycles, lead_in, curves, radius_scale, s_bends):
        normal = np.array([-np.sin(heading), np.cos(heading)])      # + lateral = right = higher lane id
        if piece[0] == "S":
            end = p + piece[1] * np.array([np.cos(heading), np.sin(heading)])
            seg = [StraightLane(p + i * lane_width * normal, end + i * lane_width * normal,
                                width=lane_width, line_types=straight_lines[i], speed_limit=speed_limit)
                   for i in range(lanes)]
            new_heading = heading
        else:
            kind, radius, turn = piece
            delta = np.deg2rad(turn)
            right = kind == "R"
            sign = 1.0 if right else -1.0
            centre = p + sign * radius * normal
            start = heading - np.pi / 2 if right else heading + np.pi / 2
            seg = [CircularLane(centre, radius - sign * i * lane_width, start, start + sign * delta,
                                clockwise=right, width=lane_width, line_types=arc_lines[i],
                                speed_limit=speed_limit) for i in range(lanes)]
            new_heading = heading + sign * delta
            end = seg[0].position(seg[0].length, 0)
        net.add_segment(seg, p[0], end[0])
        p, heading = end, new_heading
    return net


def _piece_length(piece) -> float:
    return piece[1] if piece[0] == "S" else piece[1] * np.deg2rad(piece[2])


class CourseHighwayEnv(HighwayEnv):
    """highway-env's HighwayEnv on the curved course, with continuous actions by default."""

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        utils.update_config(config, {
            "observation": {"type": "Kinematics"},
            "action": {"type": "ContinuousAction", "steering_range": [-0.05, 0.05],
                       "acceleration_range": [-12.0, 6.0], "speed_range": [0.0, 40.0]},
            "lanes_count": 4,
            "lane_width": 4.0,
            "course_cycles": 5,
            "curves": True,
            "curve_radius_scale": 1.0,
            "s_bends": False,
            "cut_in_rate": 0.0,                # per minute
            "vehicles_count": 20,
            "traffic_speed": [19.0, 25.0],     # m/s of the traffic the ego catches up with
            "ego_speed": 24.0,
            "initial_lane_id": None,
            "start_station": None,             # m along the course; None: drawn from the seed
            "duration": 120,
            "simulation_frequency": SIMULATION_HZ,
            "policy_frequency": SIMULATION_HZ,
            "screen_width": 480, "screen_height": 460, "scaling": 6.0,
            "centering_position": [0.3125, 0.5],
        })
        return config

    # -- road and traffic ----------------------------------------------------------------
    def _create_road(self) -> None:
        c = self.config
        net = build_course(c["lanes_count"], c["course_cycles"], c["lane_width"], curves=c["curves"],
                           radius_scale=c["curve_radius_scale"], s_bends=c["s_bends"])
        self.road = CourseRoad(network=net, np_random=self.np_random, record_history=self.config["show_trajectories"])

    def _create_vehicles(self) -> None:
        self._slowed: list = []
        net: CourseRoadNetwork = self.road.network
        lane_id = self.config["initial_lane_id"]
        if lane_id is None:
            lane_id = int(self.np_random.integers(self.config["lanes_count"]))
        start = self.config["start_station"]
        if start is None:        # anywhere on the course, so episodes see left and right curves alike
            start = float(self.np_random.uniform(150.0, max(150.0, net.length - 4000.0)))
        index, lane, s = net.lane_at_station(start, lane_id)
        ego = self.action_type.vehicle_class(self.road, lane.position(s, 0), lane.heading_at(s),
                                             self.config["ego_speed"])
        self.controlled_vehicles = [ego]
        self.road.vehicles.append(ego)
        for _ in range(self.config["vehicles_count"]):
            self._spawn(self.np_random.uniform(-60, 300), initial=True)

    def ego_station(self) -> float:
        return self.road.network.station(self.vehicle.lane_index,
                                         self.vehicle.lane.local_coordinates(self.vehicle.position)[0])

    def _spawn(self, offset: float, initial: bool = False, speed=None, lane_id=None) -> IDMVehicle | None:
        """Add a traffic vehicle ``offset`` m ahead of the ego (course distance), if the lane is free."""
        net: CourseRoadNetwork = self.road.network
        station = self.ego_station() + offset
        if not 20 < station < net.length - 50:
            return None
        if lane_id is None:
            lane_id = int(self.np_random.integers(self.config["lanes_count"]))
        index, lane, s = net.lane_at_station(station, lane_id)
        position = lane.position(s, 0)
        for v in self.road.vehicles:
            same_lane = v.lane_index[2] == lane_id
            if np.linalg.norm(v.position - position) < (25.0 if same_lane else 8.0):
                return None
        lo, hi = self.config["traffic_speed"]
        if speed is None:
            speed = self.np_random.uniform(lo, hi) if (initial or offset > 0) else hi + self.np_random.uniform(2, 5)
        vehicle = IDMVehicle(self.road, position, lane.heading_at(s), speed, target_lane_index=index,
                             target_speed=speed)
        vehicle.randomize_behavior()
        vehicle.check_collisions = False       # traffic-traffic contacts are not simulated; ego contacts are
        self.road.vehicles.append(vehicle)
        return vehicle

    def spawn_ahead(self, lane_id: int, distance: float, speed: float) -> bool:
        """Put a vehicle ``distance`` m ahead in lane ``lane_id`` (the expert's braking strategy)."""
        vehicle = self._spawn(distance, speed=max(speed, 8.0), lane_id=lane_id)
        if vehicle is not None:
            vehicle.enable_lane_change = False     # stay ahead until the ego has braked behind it,
            self._slowed.append((self.time + 15.0, vehicle))     # then speed up again (see _maintain_traffic)
        return vehicle is not None

    def _maintain_traffic(self) -> None:
        for item in [x for x in self._slowed if x[0] <= self.time]:
            self._slowed.remove(item)
            item[1].target_speed = self.np_random.uniform(*self.config["traffic_speed"])
            item[1].enable_lane_change = True
        ego_s = self.ego_station()
        keep = []
        for v in self.road.vehicles:
            if v is self.vehicle:
                keep.append(v)
                continue
            rel = self.road.network.station(v.lane_index, v.lane.local_coordinates(v.position)[0]) - ego_s
            if -120 < rel < 500:
                keep.append(v)
        self.road.vehicles = keep
        missing = self.config["vehicles_count"] + 1 - len(keep)
        for _ in range(min(missing, 2)):
            ahead = self.np_random.random() < 0.8
            self._spawn(self.np_random.uniform(250, 450) if ahead else -self.np_random.uniform(90, 115))
        if self.np_random.random() < self.config["cut_in_rate"] / 60.0:
            self._cut_in(ego_s)

    def _cut_in(self, ego_s: float) -> bool:
        """Make a car just ahead in a neighbour lane change into the ego's lane, a little slower
        than the ego (the benchmark's ``traffic`` level)."""
        ego, net = self.vehicle, self.road.network
        for v in self.road.vehicles:
            if v is ego or not isinstance(v, IDMVehicle) or v.lane_index[:2] != ego.lane_index[:2]:
                continue
            rel = net.station(v.lane_index, v.lane.local_coordinates(v.position)[0]) - ego_s
            if abs(v.lane_index[2] - ego.lane_index[2]) == 1 and 20 < rel < 40:
                v.target_lane_index = ego.lane_index
                v.enable_lane_change = False
                v.target_speed = max(ego.speed - self.np_random.uniform(0.0, 3.0), 10.0)
                self._slowed.append((self.time + 10.0, v))       # free again after 10 s
                return True
        return False

    def step(self, action):
        result = super().step(action)
        if self.steps % self.config["simulation_frequency"] == 0:      # once per simulated second
            self._maintain_traffic()
        return result

    def render(self):
        """Draw only the segments around the ego: highway-env draws every lane of the network on
        every frame, which on a 164-lane course is most of the render time. Pixels are identical
        (segments are >= 300 m long; the view spans less than 100 m)."""
        net: CourseRoadNetwork = self.road.network if self.road else None
        if net is None or not getattr(net, "segments", None) or self.vehicle is None:
            return super().render()
        full, k = net.graph, net.segment_of(self.vehicle.lane_index)
        net.graph = {a: full[a] for a, _ in net.segments[max(k - 1, 0):k + 2]}
        try:
            return super().render()
        finally:
            net.graph = full

    def _is_truncated(self) -> bool:
        return bool(self.time >= self.config["duration"] or self.ego_station() > self.road.network.length - 300)
