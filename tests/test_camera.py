"""The dashcam's pinhole camera: projection, its inverse on the ground, frames, defaults."""
import math

import numpy as np
import pytest
from highway_env.road.lane import StraightLane

from e2e_course.sim.camera import Camera, CameraError, car_to_world, pose_of, world_to_car


def pinhole(cam: Camera, x: float, y: float, z: float) -> tuple[float, float]:
    """The pinhole formula written out: camera at (offset, 0, height), pitched down."""
    theta = math.radians(cam.pitch_deg)
    dx, dy, dz = x - cam.forward_offset_m, y, z - cam.mount_height_m
    depth = dx * math.cos(theta) - dz * math.sin(theta)
    down = -dx * math.sin(theta) - dz * math.cos(theta)
    f = (cam.width / 2) / math.tan(math.radians(cam.hfov_deg) / 2)
    return (cam.width - 1) / 2 + f * dy / depth, (cam.height - 1) / 2 + f * down / depth


def test_ground_point_projects_where_the_pinhole_formula_says_and_back():
    cam = Camera()
    points = np.array([[20.0, 2.0, 0.0], [8.0, -1.5, 0.0], [55.0, 6.0, 0.0]])
    uv, valid = cam.project(points)
    assert valid.all()
    for (u, v), point in zip(uv, points):
        assert (u, v) == pytest.approx(pinhole(cam, *point), abs=1e-9)
    back, ok = cam.ground_point(uv[:, 0], uv[:, 1])
    assert ok.all()
    assert np.allclose(back, points, atol=1e-9)
    # round trip in pixels < 0.5 px from a grid of pixels below the horizon
    u, v = np.meshgrid(np.arange(0, cam.width, 7.0), np.arange(cam.first_ground_row, cam.height, 3.0))
    ground, ok = cam.ground_point(u, v)
    again, ok2 = cam.project(ground.reshape(-1, 3))
    assert ok.all() and ok2.all()
    assert np.abs(again - np.stack([u.ravel(), v.ravel()], axis=1)).max() < 0.5


def test_points_at_or_behind_the_camera_are_rejected():
    cam = Camera()
    behind = np.array([[cam.forward_offset_m - 1.0, 0.0, 0.0], [cam.forward_offset_m, 0.0, cam.mount_height_m],
                       [-10.0, 3.0, 1.0], [30.0, 0.0, 0.0]])
    uv, valid = cam.project(behind)
    assert valid.tolist() == [False, False, False, True]
    assert np.isnan(uv[:3]).all() and np.isfinite(uv[3]).all()


def test_horizon_row_matches_the_atan_formula_and_pixels_above_it_see_no_ground():
    for pitch in (0.0, 5.3, -3.0, 12.0):
        cam = Camera(pitch_deg=pitch)
        f = 100 / math.tan(math.radians(30))
        assert cam.horizon_row == pytest.approx(43.5 - f * math.tan(math.radians(pitch)))
        # a point very far ahead on the ground lands on the horizon row
        (_, v), = cam.project([[1e7, 0.0, 0.0]])[0]
        assert v == pytest.approx(cam.horizon_row, abs=1e-3)
    cam = Camera()
    points, valid = cam.ground_point([10.0, 10.0, 10.0], [cam.horizon_row - 3, cam.horizon_row, cam.horizon_row + 0.5])
    assert valid.tolist() == [False, False, True]
    assert np.isnan(points[:2]).all()
    assert Camera().horizon_row == pytest.approx(27.4, abs=0.1)


def test_intrinsics():
    cam = Camera()
    assert cam.focal_px == pytest.approx(100 / math.tan(math.radians(30)))
    assert np.allclose(cam.K, [[cam.focal_px, 0, 99.5], [0, cam.focal_px, 43.5], [0, 0, 1]])
    assert cam.vfov_deg == pytest.approx(math.degrees(2 * math.atan(44 / cam.focal_px)))


def test_default_crop_is_the_papers_and_sees_the_near_road_and_three_lanes_far_ahead():
    cam = Camera()
    top, bottom = cam.crop_rows()
    assert (top, bottom) == (22, 88) and bottom - top == 66
    assert top < cam.horizon_row < top + 6              # a few rows above the horizon are kept
    # the bottom row sees the ground 4-4.5 m ahead of the car centre
    near, ok = cam.ground_point(cam.cx, cam.height - 1)
    assert ok and 4.0 <= near[0] <= 4.5
    # ego lane and both neighbours (+-6 m for 4 m lanes) are in the crop at 60-80 m, each lane
    # several pixels wide
    for distance in (60.0, 70.0, 80.0):
        edges = np.array([[distance, y, 0.0] for y in (-6.0, -2.0, 2.0, 6.0)])
        uv, valid = cam.project(edges)
        assert valid.all()
        assert (uv[:, 0] > 0).all() and (uv[:, 0] < cam.width - 1).all()
        assert (uv[:, 1] > cam.horizon_row).all() and (top <= uv[:, 1]).all() and (uv[:, 1] < bottom).all()
        assert np.diff(uv[:, 0]).min() > 6.0


def test_crop_that_leaves_no_road_is_refused():
    cam = Camera()
    with pytest.raises(CameraError, match="bottom"):
        cam.crop_rows(bottom=cam.first_ground_row)
    with pytest.raises(CameraError, match="margin_above_horizon"):
        cam.crop_rows(margin_above_horizon=cam.first_ground_row + 1)
    assert cam.crop_rows(margin_above_horizon=0, bottom=60) == (28, 60)


@pytest.mark.parametrize("settings, name", [
    ({"hfov_deg": 0.0}, "hfov_deg"), ({"hfov_deg": 180.0}, "hfov_deg"), ({"hfov_deg": -5.0}, "hfov_deg"),
    ({"mount_height_m": 0.0}, "mount_height_m"), ({"mount_height_m": -1.0}, "mount_height_m"),
    ({"width": 0}, "width"), ({"height": 0}, "height"), ({"width": 2.5}, "width"),
    ({"pitch_deg": 30.0}, "pitch_deg"), ({"pitch_deg": -30.0}, "pitch_deg"),
    ({"forward_offset_m": float("nan")}, "forward_offset_m"),
])
def test_bad_camera_settings_name_the_setting_and_its_range(settings, name):
    with pytest.raises(CameraError, match=name) as error:
        Camera(**settings)
    assert isinstance(error.value, ValueError)
    message = str(error.value)
    assert "finite" in message or any(mark in message for mark in "[(>")     # the allowed range


def test_world_to_car_follows_highway_envs_convention_lateral_plus_is_right():
    # highway-env: StraightLane lateral + is direction_lateral = (-dy, dx); for heading 0 that
    # is world +y, the lane to the right (higher lane index)
    lane = StraightLane([0.0, 0.0], [100.0, 0.0])
    right_of_lane = lane.position(30.0, +4.0)
    assert right_of_lane[1] > 0
    car = world_to_car([right_of_lane], (0.0, 0.0, 0.0))
    assert car[0, 1] == pytest.approx(4.0)               # car y: right
    uv, _ = Camera().project(car)
    assert uv[0, 0] > Camera().cx                        # and it shows right of the image centre
    # a heading rotates the frames; round trips are exact
    pose = (12.0, -3.0, 0.7)
    world = np.array([[40.0, 7.0, 1.2], [-5.0, 2.0, 0.0]])
    assert np.allclose(car_to_world(world_to_car(world, pose), pose), world)
    ahead = car_to_world([[10.0, 0.0, 0.0]], pose)[0]
    assert ahead[:2] == pytest.approx([12.0 + 10 * math.cos(0.7), -3.0 + 10 * math.sin(0.7)])


def test_pose_of_a_vehicle():
    class Car:
        position, heading = np.array([3.0, 4.0]), 0.25
    assert pose_of(Car()) == (3.0, 4.0, 0.25)
