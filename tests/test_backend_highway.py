"""The highway backend: the course's env behind the backend protocol (status, failures, views)."""
import numpy as np
import pytest

from e2e_course.drive.backends import BackendError, make_backend
from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.controls import Controls
from e2e_course.sim.road import build_course, course_plan
from e2e_course.sim.views import TOPDOWN_SHAPE, ViewError


def test_course_has_left_and_right_curves_of_highway_radius():
    net = build_course(lanes=4, cycles=5)
    radii = [(lanes[0].radius, lanes[0].direction) for a in net.graph.values() for lanes in a.values()
             if hasattr(lanes[0], "radius")]
    assert {d for _, d in radii} == {1, -1}
    assert all(500 <= r <= 1000 for r, _ in radii)
    assert net.length > 15_000          # > 10 min at 25 m/s
    # the spatial index finds the same lane as a full scan
    for station in (100.0, 2345.0, 9000.0):
        index, lane, s = net.lane_at_station(station, 2)
        p = lane.position(s, 0.3)
        assert net.get_closest_lane_index(p) == index
        assert super(type(net), net).get_closest_lane_index(p) == index


def test_frames_are_headless_coloured_and_views_differ_in_a_curve():
    frames = {}
    for view in ("heading", "world"):
        b = HighwayBackend(view=view, scenario={"vehicles_count": 3, "start_station": 900.0,
                                                "initial_lane_id": 1})
        obs = b.reset(seed=0)
        for _ in range(20):
            obs = b.step(Controls(8, 20))
        frames[view] = obs.frame
        assert obs.frame.shape == TOPDOWN_SHAPE and obs.frame.dtype == np.uint8
        assert obs.frame.std() > 5          # not all black (what the dummy SDL video driver gives)
        b.close()
    # in a curve, the heading-aligned view keeps the lane markings horizontal; the world view does not
    diff = np.abs(frames["heading"].astype(int) - frames["world"].astype(int)).mean()
    assert diff > 2


def test_forced_drift_is_detected_as_out_of_lane():
    b = HighwayBackend(scenario={"vehicles_count": 0, "curves": False, "initial_lane_id": 1}, frames=False)
    obs = b.reset(seed=1)
    lateral, flagged_at = [], None
    for k in range(150):
        obs = b.step(Controls(12, 20))
        lateral.append(obs.status.lateral_offset)
        if obs.status.out_of_lane:
            flagged_at = k
            break
    assert flagged_at is not None, "drift never left the lane"
    width = obs.status.lane_width
    assert lateral[-1] > (width + 2.0) / 2 >= lateral[-2]      # fires the first step past the rule
    assert obs.status.lane_index == 1                          # still measured from the assigned lane


def test_collision_is_detected():
    b = HighwayBackend(scenario={"vehicles_count": 0, "curves": False, "initial_lane_id": 1}, frames=False)
    obs = b.reset(seed=2)
    assert b.spawn_vehicle_ahead(30.0, 8.0)
    for _ in range(150):
        obs = b.step(Controls(0, 60))
        if obs.status.collided:
            break
    assert obs.status.collided
    obs = b.intervene()
    assert not obs.status.collided and abs(obs.status.lateral_offset) < 1e-6


def test_status_reports_car_ahead_and_curvature():
    b = HighwayBackend(scenario={"vehicles_count": 0, "initial_lane_id": 0, "start_station": 900.0}, frames=False)
    obs = b.reset(seed=3)
    assert obs.status.curvature == pytest.approx(1 / 700)      # the first right-hand curve
    b.spawn_vehicle_ahead(50.0, 15.0)
    obs = b.step(Controls(0, 20))
    assert obs.status.front_gap == pytest.approx(45.0, abs=2.0) and obs.status.front_speed == pytest.approx(15.0, abs=0.5)


def test_stock_highway_v0_stays_selectable():
    b = HighwayBackend(road="highway-v0", view="heading", scenario={"vehicles_count": 5})
    obs = b.step(Controls(0, 20)) if b.reset(seed=0) else None
    assert obs.frame.shape == TOPDOWN_SHAPE and obs.status.lane_width == pytest.approx(4.0)


def test_unknown_backend_and_view():
    with pytest.raises(BackendError, match="carla"):
        make_backend("carla")
    with pytest.raises(ViewError, match="view must be one of .*cockpit"):
        HighwayBackend(view="cockpit")


def test_same_seed_same_frames():
    a = HighwayBackend(scenario={"vehicles_count": 6}).reset(seed=5).frame
    b = HighwayBackend(scenario={"vehicles_count": 6}).reset(seed=5).frame
    assert np.array_equal(a, b)


def test_tight_curves_and_s_bends_stay_within_the_index_heading():
    plan = course_plan(cycles=1, radius_scale=0.5, s_bends=True)
    radii = [p[1] for p in plan if p[0] != "S"]
    assert min(radii) == pytest.approx(300.0) and max(radii) == pytest.approx(450.0)
    heading = 0.0
    for p in plan:
        if p[0] != "S":
            heading += (1 if p[0] == "R" else -1) * p[2]
            assert abs(heading) <= 25
    assert heading == 0
