"""The dashcam renderer: perspective, markings as highway-env defines them, boxes, lighting."""
import math

import numpy as np
import pytest
from highway_env.road.lane import (
    CircularLane,
    LineType,
    PolyLaneFixedWidth,
    SineLane,
    StraightLane,
)
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from e2e_course.sim.camera import Camera, car_to_world
from e2e_course.sim.dashcam import (
    BONNET,
    CLASSES,
    MARKING,
    ROAD,
    SHOULDER,
    SKY,
    STRIPE_LENGTH,
    STRIPE_SPACING,
    STRIPE_WIDTH,
    VEHICLE,
    DashcamRenderer,
    Lighting,
)
from e2e_course.sim.road import build_course

WIDTH = 4.0


def straight_road(lanes: int = 3, length: float = 3000.0) -> Road:
    """highway-env lanes along +x, lane i centred on y = 4 i, solid edges, dashed between."""
    c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
    types = [[c, s]] + [[n, s]] * (lanes - 2) + [[n, c]]
    net = RoadNetwork()
    for i in range(lanes):
        net.add_lane("a", "b", StraightLane([0.0, i * WIDTH], [length, i * WIDTH], width=WIDTH, line_types=types[i]))
    return Road(network=net)


class Car:
    """A minimal vehicle: what the renderer reads from highway-env's."""

    def __init__(self, x, y, heading=0.0, length=5.0, width=2.0):
        self.position, self.heading = np.array([x, y], float), heading
        self.LENGTH, self.WIDTH = length, width


car = Car


def scene(road: Road, ego, *others) -> Road:
    road.vehicles = [ego, *others]
    return road


@pytest.fixture(scope="module")
def renderer():
    return DashcamRenderer()


def line_centres(labels: np.ndarray, row: int) -> np.ndarray:
    """Centre columns of the runs of marking pixels on one row (not those the border cuts)."""
    marked = np.flatnonzero(labels[row] == MARKING)
    if marked.size == 0:
        return marked.astype(float)
    runs = np.split(marked, np.flatnonzero(np.diff(marked) > 1) + 1)
    return np.array([run.mean() for run in runs if run[0] > 0 and run[-1] < labels.shape[1] - 1])


def fit_lines(labels: np.ndarray, cam: Camera, pose, lines_y, rows) -> dict:
    """u = a + b v per line, from the marking runs assigned to the nearest line (world y)."""
    points = {y: [] for y in lines_y}
    for v in rows:
        for u in line_centres(labels, v):
            ground, ok = cam.ground_point(u, v)
            y_world = car_to_world([ground], pose)[0, 1]
            nearest = min(lines_y, key=lambda y: abs(y - y_world))
            if ok and abs(nearest - y_world) < 0.5:
                points[nearest].append((v, u))
    fits = {}
    for y, vu in points.items():
        vu = np.array(vu)
        if len(vu) >= 6:
            fits[y] = np.polyfit(vu[:, 0], vu[:, 1], 1)      # (b, a)
    return fits


def vanishing_points(fits: dict) -> np.ndarray:
    lines = list(fits.values())
    out = []
    for i in range(len(lines)):
        for j in range(i + 1, len(lines)):
            (b1, a1), (b2, a2) = lines[i], lines[j]
            v = (a2 - a1) / (b1 - b2)
            out.append((a1 + b1 * v, v))
    return np.array(out)


# -- perspective ----------------------------------------------------------------------------
@pytest.mark.parametrize("heading_deg", [0.0, 3.0])
def test_straight_road_markings_meet_at_one_vanishing_point_on_the_horizon(renderer, heading_deg):
    cam = renderer.camera
    heading = math.radians(heading_deg)
    road = scene(straight_road(), car(200.0, 4.0, heading))
    _, labels = renderer.render(road, road.vehicles[0], labels=True)
    fits = fit_lines(labels, cam, (200.0, 4.0, heading), (-2.0, 2.0, 6.0, 10.0),
                     range(cam.first_ground_row + 6, cam.height))
    assert len(fits) >= 3
    points = vanishing_points(fits)
    expected_u = cam.cx - cam.focal_px * math.tan(heading) / math.cos(math.radians(cam.pitch_deg))
    assert np.abs(points[:, 1] - cam.horizon_row).max() < 1.0
    assert np.abs(points[:, 0] - expected_u).max() < 1.5
    assert np.ptp(points, axis=0).max() < 1.5


def test_moving_the_ego_right_moves_the_markings_left_by_the_pinhole_amount(renderer):
    cam, row = renderer.camera, 70
    road = straight_road()
    before = renderer.render(scene(road, car(200.0, 4.0)), road.vehicles[0], labels=True)[1]
    after = renderer.render(scene(road, car(200.0, 5.0)), road.vehicles[0], labels=True)[1]
    theta = math.radians(cam.pitch_deg)
    depth = cam.mount_height_m / (math.sin(theta) + (row - cam.cy) / cam.focal_px * math.cos(theta))
    expected = -cam.focal_px * 1.0 / depth                     # -1 m in the car frame
    left, right = line_centres(before, row), line_centres(after, row)
    assert len(left) == len(right) == 2                        # the ego lane's two lines
    assert expected < -10
    assert np.abs((right - left) - expected).max() < 1.0


def test_a_mirrored_scene_renders_the_mirrored_frame(renderer):
    road = straight_road()
    frames = []
    for sign in (1, -1):
        ego = car(200.0, 4.0 + sign * 0.6, sign * 0.02)
        other = car(222.0, 4.0 + sign * 4.0, sign * 0.05)         # a car ahead in a neighbour lane
        frames.append(DashcamRenderer(seed=3).render(scene(road, ego, other), ego).astype(int))
    difference = np.abs(np.fliplr(frames[1]) - frames[0])
    assert difference.mean() < 0.3
    assert np.quantile(difference, 0.99) <= 8


def test_the_dashes_are_highway_envs_and_move_with_the_car(renderer):
    road = straight_road()
    at = lambda x: renderer.render(scene(road, car(x, 4.0)), road.vehicles[0], labels=True)[1]
    start = at(200.0)
    assert (at(200.0 + STRIPE_SPACING) == start).mean() > 0.999      # one period on: the same picture
    moved = at(201.5)
    ground = slice(Camera().first_ground_row, None)
    assert (moved[ground] != start[ground]).sum() > 100               # markings move as the car drives


# -- agreement with highway-env's own lane geometry -----------------------------------------
def expected_marks(lanes, world_points, margin):
    """Per point: +1 surely on a line highway-env draws, -1 surely off every line, 0 unsure."""
    verdict = np.full(len(world_points), -1)
    for i, p in enumerate(world_points):
        for lane in lanes:
            s, r = lane.local_coordinates(p)
            if not 0.0 <= s <= lane.length:
                continue
            for side in (0, 1):
                kind = lane.line_types[side]
                if kind == LineType.NONE:
                    continue
                across = abs(r - (side - 0.5) * lane.width)
                if across > STRIPE_WIDTH / 2 + margin[i]:
                    continue
                phase = s % STRIPE_SPACING
                inside_dash = kind != LineType.STRIPED or margin[i] < phase < STRIPE_LENGTH - margin[i]
                outside_dash = kind == LineType.STRIPED and STRIPE_LENGTH + margin[i] < phase < STRIPE_SPACING - margin[i]
                if across < STRIPE_WIDTH / 2 - margin[i] and inside_dash:
                    verdict[i] = 1
                elif verdict[i] != 1 and not outside_dash:
                    verdict[i] = 0
    return verdict


def course_ego(segment: int, s: float = 60.0, lane_id: int = 1):
    net = build_course(cycles=1)
    a, b = net.segments[segment]
    lane = net.graph[a][b][lane_id]
    return Road(network=net), car(*lane.position(s, 0.3), lane.heading_at(s) + 0.01), net.graph[a][b]


def sine_road():
    net = RoadNetwork()
    c, s, n = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
    for i, types in enumerate([[c, s], [n, c]]):
        net.add_lane("a", "b", SineLane([0.0, i * WIDTH], [800.0, i * WIDTH], 2.0, 2 * math.pi / 90, 0.3,
                                        width=WIDTH, line_types=types))
    lanes = net.graph["a"]["b"]
    return Road(network=net), car(*lanes[0].position(200.0, 0.0), lanes[0].heading_at(200.0)), lanes


def straight_case():
    road = straight_road(4)
    return road, car(300.0, 4.3, 0.01), road.network.graph["a"]["b"]


@pytest.mark.parametrize("make", [
    straight_case,
    lambda: course_ego(2),          # right arc, R 700 m
    lambda: course_ego(4),          # left arc, R 800 m
    sine_road,
], ids=["straight", "right-arc", "left-arc", "sine"])
def test_markings_are_where_highway_env_draws_them(renderer, make):
    road, ego, lanes = make()
    cam = renderer.camera
    _, labels = renderer.render(scene(road, ego), ego, labels=True)
    v, u = np.mgrid[50:cam.height, 0:cam.width]
    v, u = v.ravel().astype(float), u.ravel().astype(float)
    ground, _ = cam.ground_point(u, v)
    # half the pixel's footprint on the ground, and a bit: a pixel further inside a line than
    # that is all line (labelled marking), further outside is none of it
    right, _ = cam.ground_point(u + 1.0, v)
    below, _ = cam.ground_point(u, v + 1.0)
    margin = 0.5 * (np.linalg.norm(right - ground, axis=1) + np.linalg.norm(below - ground, axis=1)) + 0.01
    world = car_to_world(ground, (ego.position[0], ego.position[1], ego.heading))[:, :2]
    verdict = expected_marks(lanes, world, margin)
    got = labels[v.astype(int), u.astype(int)] == MARKING
    assert (verdict == 1).sum() > 30 and (verdict == -1).sum() > 500
    assert got[verdict == 1].mean() > 0.99
    assert got[verdict == -1].mean() < 0.005


def test_course_network_uses_its_segments_and_sees_the_curve_ahead(renderer):
    net = build_course(cycles=1)
    a, b = net.segments[1]                                  # the straight before the right arc
    lane = net.graph[a][b][1]
    ego = car(*lane.position(lane.length - 120.0, 0.0), lane.heading_at(0.0))
    road = scene(Road(network=net), ego)
    groups = renderer._groups_in_view(net, (ego.position[0], ego.position[1], ego.heading))
    assert {type(g.lanes[0]) for g, _ in groups} == {StraightLane, CircularLane}
    _, labels = renderer.render(road, ego, labels=True)
    near = labels[80, 90:110]
    assert np.isin(near, (ROAD, MARKING)).all()


def test_highway_envs_stock_network(renderer):
    road = Road(network=RoadNetwork.straight_road_network(4))   # highway-v0's road
    ego = Vehicle(road, [150.0, 4.0], 0.0)
    other = Vehicle(road, [170.0, 8.0], 0.0)
    road.vehicles = [ego, other]
    _, labels = renderer.render(road, ego, labels=True)
    assert (labels == VEHICLE).sum() > 50
    assert (labels == MARKING).sum() > 100 and (labels == SHOULDER).sum() > 20


# -- vehicles -------------------------------------------------------------------------------
def vehicle_pixels(renderer, *others):
    road = straight_road()
    ego = car(200.0, 4.0)
    return renderer.render(scene(road, ego, *others), ego, labels=True)


def test_a_vehicle_ahead_covers_the_centre_and_shrinks_with_distance(renderer):
    cam = renderer.camera
    _, near = vehicle_pixels(renderer, car(210.0, 4.0))
    _, far = vehicle_pixels(renderer, car(240.0, 4.0))
    centre = near[:, int(cam.cx) - 3:int(cam.cx) + 5]
    assert (centre == VEHICLE).any(axis=0).all()
    rows = np.flatnonzero((near == VEHICLE).any(axis=1))
    assert rows.min() < cam.horizon_row + 1 < rows.max()          # a 1.5 m box from a 1.4 m camera
    assert 0 < (far == VEHICLE).sum() < (near == VEHICLE).sum() / 4


def test_a_nearer_vehicle_hides_a_farther_one(renderer):
    near, far = car(213.0, 4.0), car(235.0, 4.0)
    both_rgb, both = vehicle_pixels(renderer, far, near)
    near_rgb, near_only = vehicle_pixels(renderer, near)
    far_rgb, far_only = vehicle_pixels(renderer, far)
    assert renderer.colour_of(near) != renderer.colour_of(far)
    assert ((far_only == VEHICLE) <= (near_only == VEHICLE)).all()     # the far box is inside the near one
    assert (both == near_only).all()
    hidden = far_only == VEHICLE
    assert (both_rgb[hidden] == near_rgb[hidden]).all(axis=1).mean() > 0.97
    assert (both_rgb[hidden] != far_rgb[hidden]).any(axis=1).mean() > 0.9


def test_boxes_show_their_visible_faces_shaded_and_clip_at_the_camera(renderer):
    # a car cutting in from the right, its rear behind the camera: clipped at the near plane
    frame, labels = vehicle_pixels(renderer, car(202.0, 6.0))
    columns = np.flatnonzero((labels == VEHICLE).any(axis=0))
    assert columns.size > 40 and columns.max() == renderer.camera.width - 1
    # a car ahead-left shows two faces (rear and right side) in two shades
    frame, labels = vehicle_pixels(renderer, car(215.0, 0.0))
    colours = {tuple(c) for c in frame[labels == VEHICLE]}
    assert len(colours) >= 2


def test_colours_are_deterministic_per_seed_and_distinct():
    cars = [car(210.0 + 12 * i, 4.0 * (i % 3)) for i in range(6)]
    a, b, c = DashcamRenderer(seed=1), DashcamRenderer(seed=1), DashcamRenderer(seed=2)
    colours_a = [a.colour_of(v) for v in cars]
    assert colours_a == [b.colour_of(v) for v in cars]
    assert colours_a != [c.colour_of(v) for v in cars]
    assert len(set(colours_a)) == len(cars)
    assert a.colour_of(cars[0]) == colours_a[0]                     # kept once given


# -- determinism, frames, lighting ------------------------------------------------------------
def test_the_same_state_renders_the_same_pixels():
    road = straight_road()
    ego = car(200.0, 4.0)
    state = scene(road, ego, car(220.0, 4.0), car(240.0, 8.0, 0.1))
    first = DashcamRenderer(seed=5)
    frame = first.render(state, ego)
    assert frame.dtype == np.uint8 and frame.shape == (88, 200, 3)
    assert (first.render(state, ego) == frame).all()
    assert (first.render(state, ego, labels=True)[0] == frame).all()
    assert (DashcamRenderer(seed=5).render(state, ego) == frame).all()


def test_frames_are_not_black_with_sky_above_the_horizon_and_road_below(renderer):
    cam = renderer.camera
    frame, labels = vehicle_pixels(renderer)
    assert frame.mean() > 60
    sky_rows = slice(0, int(cam.horizon_row))
    assert (labels[sky_rows] == SKY).all()
    sky = frame[sky_rows].reshape(-1, 3).astype(int)
    assert (sky[:, 2] > sky[:, 0] + 20).all()                       # blue
    assert np.isin(labels[int(cam.horizon_row) + 4:, 95:105], (ROAD, MARKING)).all()
    assert CLASSES[SKY] == "sky" and len(set(CLASSES)) == len(CLASSES)


def test_the_bonnet_covers_the_bottom_when_asked(renderer):
    road = scene(straight_road(), car(200.0, 4.0))
    plain = renderer.render(road, road.vehicles[0])
    frame, labels = DashcamRenderer(bonnet=True).render(road, road.vehicles[0], labels=True)
    assert (labels[-1, 40:160] == BONNET).all() and not (labels[:50] == BONNET).any()
    assert (frame[:50] == plain[:50]).all()


@pytest.mark.parametrize("time_of_day", ["day", "dusk", "overcast", "night"])
def test_every_time_of_day_renders_a_visible_road(time_of_day):
    road = scene(straight_road(), car(200.0, 4.0), car(215.0, 4.0))
    frame = DashcamRenderer(lighting=Lighting(time_of_day)).render(road, road.vehicles[0])
    assert frame.max() > 100 and frame[-20:].mean() > 10


def test_shadows_are_bands_fixed_on_the_road():
    road = straight_road()
    ego = car(200.0, 4.0)
    lit = DashcamRenderer(lighting=Lighting(shadows=1.0, shadow_strength=0.6))
    plain = DashcamRenderer().render(scene(road, ego), ego).astype(int)
    shaded = lit.render(scene(road, ego), ego).astype(int)
    darker = (plain - shaded).sum(axis=2) > 30
    assert darker.any() and not (shaded > plain + 1).any()
    rows = np.flatnonzero(darker[:, 90:110].all(axis=1))
    assert rows.size > 0                                            # a band across the ego lane
    # the same bands, seen from 3 m further on, are 3 m nearer: lower in the image
    moved = lit.render(scene(road, car(203.0, 4.0)), road.vehicles[0]).astype(int)
    plain_moved = DashcamRenderer().render(road, road.vehicles[0]).astype(int)
    rows_moved = np.flatnonzero(((plain_moved - moved).sum(axis=2) > 30)[:, 90:110].all(axis=1))
    assert rows_moved.size > 0 and rows_moved.max() != rows.max()


@pytest.mark.parametrize("settings, name", [
    ({"time_of_day": "noon"}, "time_of_day"), ({"brightness": 0.0}, "brightness"),
    ({"brightness": 3.0}, "brightness"), ({"shadows": 1.5}, "shadows"),
    ({"shadow_strength": -0.1}, "shadow_strength"), ({"shadow_spacing_m": 0.0}, "shadow_spacing_m"),
    ({"shadow_length_m": (5.0, 50.0)}, "shadow_length_m"),
])
def test_bad_lighting_names_the_setting(settings, name):
    with pytest.raises(ValueError, match=name):
        Lighting(**settings)


def test_bad_renderer_settings_and_unsupported_lanes():
    with pytest.raises(ValueError, match="shoulder_width_m"):
        DashcamRenderer(shoulder_width_m=0.0)
    with pytest.raises(TypeError, match="camera"):
        DashcamRenderer(camera="dashcam")
    net = RoadNetwork()
    net.add_lane("a", "b", PolyLaneFixedWidth([(0.0, 0.0), (50.0, 0.0), (100.0, 5.0)]))
    road = Road(network=net)
    with pytest.raises(NotImplementedError, match="PolyLaneFixedWidth"):
        DashcamRenderer().render(scene(road, car(10.0, 0.0)), road.vehicles[0])
