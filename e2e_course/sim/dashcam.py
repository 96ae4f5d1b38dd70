"""Driver's-eye (dashcam) frames drawn from highway-env's state, with no pygame (notebook 01).

``DashcamRenderer.render(road, ego)`` draws what the ``Camera`` on the ego car sees: a sky
gradient, the flat ground in exact perspective (grass, a shoulder strip, asphalt and the lane
markings exactly as highway-env defines them), every other vehicle as a shaded 3D box, and an
optional bonnet. With ``labels=True`` it also returns a class map (codes index ``CLASSES``),
which the saliency notebook uses to measure where a network looks.

How the road is drawn: each pixel's ground point in the car frame is computed once; per frame
those points go, by one affine map, to the local coordinates of the few lane groups near the
ego -- parallel straight lanes (projection on the direction; ``SineLane`` subtracts its
offset) or concentric arcs (distance to the centre and angle). Lateral coordinates are counted
in lane widths (boundary k at k - 1/2 lanes from the first lane's centre) and longitudinal ones
in dash periods. Each pixel's ground footprint (the pixel's size on the ground along and
across the lane) is precomputed too, so the asphalt, the lines, the dashes and the shadows are
anti-aliased analytically: a layer's coverage of a pixel is the fraction of the footprint it
covers (a box filter), with no supersampling. The arithmetic uses OpenCV's threshold and
addWeighted where numpy's scalar minimum/maximum are several times slower.
"""
from __future__ import annotations

import functools
import math
import weakref
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from highway_env.road.graphics import LaneGraphics
from highway_env.road.lane import CircularLane, LineType, SineLane, StraightLane

from ..errors import CourseError
from .camera import Camera, pose_of

CLASSES = ("sky", "grass", "shoulder", "road", "marking", "vehicle", "bonnet")
SKY, GRASS, SHOULDER, ROAD, MARKING, VEHICLE, BONNET = range(len(CLASSES))

# highway-env's markings (highway_env/road/graphics.py): a dash starts every STRIPE_SPACING m
# of the lane's longitudinal coordinate (from s = 0) and is STRIPE_LENGTH m long.
STRIPE_SPACING = float(LaneGraphics.STRIPE_SPACING)
STRIPE_LENGTH = float(LaneGraphics.STRIPE_LENGTH)
STRIPE_WIDTH = float(LaneGraphics.STRIPE_WIDTH)

# Scene colours (RGB) at brightness 1.
GRASS_RGB = (72, 122, 52)
SHOULDER_RGB = (128, 120, 106)
ASPHALT_RGB = (92, 92, 96)
MARKING_RGB = (236, 236, 230)
BONNET_RGB = (48, 56, 72)
TAIL_LIGHT_RGB = (200, 28, 22)
# Car paints, well apart from each other and from the asphalt.
PALETTE = ((200, 32, 32), (32, 72, 170), (232, 232, 226), (28, 28, 32), (168, 172, 178),
           (222, 182, 32), (32, 122, 62), (232, 112, 22), (112, 32, 112), (82, 162, 204),
           (122, 72, 42), (214, 92, 142))

# brightness, sky at the zenith, sky at the horizon, ground haze, tint of lit surfaces
TIMES_OF_DAY = {
    "day": (1.0, (70, 120, 200), (180, 202, 228), (188, 198, 210), (1.0, 1.0, 1.0)),
    "dusk": (0.65, (45, 55, 105), (235, 145, 85), (190, 140, 115), (1.0, 0.86, 0.74)),
    "overcast": (0.85, (140, 146, 156), (196, 199, 204), (188, 190, 194), (0.96, 0.98, 1.0)),
    "night": (0.25, (6, 8, 20), (26, 30, 48), (24, 26, 36), (0.85, 0.9, 1.0)),
}
FOG_DISTANCE_M = 500.0          # ground this far away is all haze; it hides the far aliasing
LIGHT_CAR = np.array([-0.6, 0.0, 0.8])       # towards the key light, in the ego's car frame
AMBIENT, DIFFUSE = 0.55, 0.45
NEAR_M = 0.25                   # near clipping plane (camera depth) of the vehicle boxes
HEADLIGHT_GAIN = 0.6            # brightness the ego's headlights add on the road at night
TAIL_LIGHT_RANGE_M = 45.0       # beyond, a tail light is under a pixel

class LightingError(CourseError, ValueError):
    """A lighting or renderer setting out of its range (the message names the setting)."""


@dataclass(frozen=True)
class Lighting:
    """Time of day, brightness and shadow bands across the road (notebook 01).

    ``time_of_day`` ("day", "dusk", "overcast", "night") sets the sky, the haze, a tint and a
    default brightness, which ``brightness`` overrides; at night the ego's headlights light
    the road ahead. Shadows are bands across the road fixed in the world (bridges, trees):
    the road is cut in stretches of ``shadow_spacing_m``, and a fraction ``shadows`` of them
    (0: off, the default) has one band, at a seeded position, ``shadow_length_m`` long,
    darkening the ground by ``shadow_strength``.
    """

    time_of_day: str = "day"
    brightness: float | None = None
    shadows: float = 0.0
    shadow_strength: float = 0.5
    shadow_spacing_m: float = 40.0
    shadow_length_m: tuple[float, float] = (3.0, 12.0)
    shadow_seed: int = 0

    def __post_init__(self):
        if self.time_of_day not in TIMES_OF_DAY:
            raise LightingError(f"Lighting.time_of_day={self.time_of_day!r}: must be one of {', '.join(TIMES_OF_DAY)}")
        if self.brightness is not None and not 0.0 < self.brightness <= 2.0:
            raise LightingError(f"Lighting.brightness={self.brightness}: must be in (0, 2], or None for the time "
                                "of day's")
        for name in ("shadows", "shadow_strength"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise LightingError(f"Lighting.{name}={getattr(self, name)}: must be in [0, 1]")
        if not self.shadow_spacing_m > 0.0:
            raise LightingError(f"Lighting.shadow_spacing_m={self.shadow_spacing_m}: must be > 0 m")
        lo, hi = self.shadow_length_m
        if not 0.0 < lo <= hi < self.shadow_spacing_m:
            raise LightingError(f"Lighting.shadow_length_m={self.shadow_length_m}: must be (min, max) with "
                                f"0 < min <= max < shadow_spacing_m={self.shadow_spacing_m}")

    @property
    def scene_brightness(self) -> float:
        return TIMES_OF_DAY[self.time_of_day][0] if self.brightness is None else float(self.brightness)

    @property
    def has_shadows(self) -> bool:
        return self.shadows > 0 and self.shadow_strength > 0

    def sky_colours(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(zenith, horizon, haze) RGB, scaled by any brightness override."""
        base, top, horizon, haze, _ = TIMES_OF_DAY[self.time_of_day]
        scale = self.scene_brightness / base
        return tuple(np.array(c, dtype=np.float32) * scale for c in (top, horizon, haze))

    def lit(self, rgb) -> np.ndarray:
        """A surface colour under this light (brightness times the time of day's tint)."""
        tint = np.array(TIMES_OF_DAY[self.time_of_day][4], dtype=np.float32)
        return np.array(rgb, dtype=np.float32) * tint * self.scene_brightness


# -- fast elementwise helpers (float32, contiguous) -------------------------------------------
def _trunc(x, hi: float):
    """min(x, hi)."""
    return cv2.threshold(x, hi, 0.0, cv2.THRESH_TRUNC)[1]


def _relu(x, out=None):
    """max(x, 0)."""
    return cv2.threshold(x, 0.0, 0.0, cv2.THRESH_TOZERO, dst=out)[1]


def _affine(gx, gy, coeffs) -> np.ndarray:
    a, b, c = coeffs
    return cv2.addWeighted(gx, a, gy, b, c)


def _box(plus, minus, hi: float, inv):
    """Coverage of [0, hi] by the footprints [minus, plus] (a box filter): the clamped ends'
    difference times inv = 1 / (plus - minus)."""
    cov = _relu(_trunc(plus, hi))
    cov -= _relu(_trunc(minus, hi))
    cov *= inv
    return cov


def _dash_cumulative(x):
    """Dash length in [0, x] (x in periods) of highway-env's pattern: a dash [0, d) per period."""
    n = np.floor(x)
    return cv2.addWeighted(n, STRIPE_LENGTH / STRIPE_SPACING, _trunc(x - n, STRIPE_LENGTH / STRIPE_SPACING), 1.0, 0.0)


def _hash_uniforms(cells: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three deterministic uniforms in [0, 1) per integer cell (an integer hash, lowbias32)."""
    h = cells.astype(np.int64).astype(np.uint32)
    h *= np.uint32(0x9E3779B1)
    h ^= np.uint32((seed * 0x85EBCA77 + 0x27D4EB2F) & 0xFFFFFFFF)
    h ^= h >> np.uint32(16)
    h *= np.uint32(0x7FEB352D)
    h ^= h >> np.uint32(15)
    h *= np.uint32(0x846CA68B)
    h ^= h >> np.uint32(16)
    scale = np.float32(1 / 1024)
    return tuple((h >> np.uint32(shift) & np.uint32(1023)).astype(np.float32) * scale for shift in (0, 10, 20))


# -- lane groups: lanes that share one local frame ---------------------------------------------
def _line_code(line_type) -> int:
    if line_type in (LineType.CONTINUOUS, LineType.CONTINUOUS_LINE):
        return 2
    return 1 if line_type == LineType.STRIPED else 0


class _LaneGroup:
    """n adjacent lanes of one width in one local frame: lateral q in lane widths from the
    first lane's centre (boundary k at q = k - 1/2), longitudinal t in dash periods along it.

    Boundary k's line is the stronger of the two lane sides that meet there (highway-env
    draws both); ``code_lut`` holds its code minus one (-1 none, 0 striped, 1 solid) and
    ``scale_lut`` the ratio from t to the longitudinal coordinate of the lane whose dashes
    they are (1 except on arcs), both indexed by k + 1 (0 and n + 2: beyond the road).
    """

    def __init__(self, lanes: list, station_offset: float):
        self.lanes, self.n = lanes, len(lanes)
        self.width, self.length = float(lanes[0].width), float(lanes[0].length)
        self.station_offset = station_offset
        codes, owners = [], []
        for k in range(self.n + 1):
            left = lanes[k - 1].line_types[1] if k > 0 else LineType.NONE
            right = lanes[k].line_types[0] if k < self.n else LineType.NONE
            codes.append(max(_line_code(left), _line_code(right)))
            owners.append(k - 1 if left == LineType.STRIPED or k == self.n else k)
        self.has_dashes = 1 in codes
        self.code_lut = np.full(256, -1.0, np.float32)
        self.code_lut[1:self.n + 2] = np.array(codes) - 1.0
        if not self.has_dashes:
            self.code_lut += 1.0
        self.scale_lut = np.ones(256, np.float32)
        self.scale_lut[1:self.n + 2] = [self._lane_scale(lanes[i]) for i in owners]
        self.uniform_scale = bool(np.all(self.scale_lut == 1.0))

    def _lane_scale(self, lane) -> float:
        return 1.0

    def outline(self, margin: float) -> np.ndarray:
        """World points around the group (the road plus ``margin`` m on both sides)."""
        lo, hi = -self.width / 2 - margin, (self.n - 0.5) * self.width + margin
        s = np.linspace(0.0, self.length, int(self.length // 10.0) + 2)
        return np.array([self.lanes[0].position(si, r) for r in (lo, hi) for si in s])


def _frame_coefficients(pose, origin, axis) -> tuple[float, float, float]:
    """(a, b, c): axis . (world point - origin) = a gx + b gy + c for car-frame ground (gx, gy)."""
    ex, ey, heading = pose
    c, s = math.cos(heading), math.sin(heading)
    ax, ay = axis
    return c * ax + s * ay, -s * ax + c * ay, (ex - origin[0]) * ax + (ey - origin[1]) * ay


class _StraightGroup(_LaneGroup):
    """Parallel ``StraightLane``s (or ``SineLane``s with one sine) starting side by side."""

    def __init__(self, lanes, station_offset):
        super().__init__(lanes, station_offset)
        ref = lanes[0]
        self.heading = float(ref.heading)
        self.sine = (ref.amplitude, ref.pulsation, ref.phase) if isinstance(ref, SineLane) else None

    def outline(self, margin):
        ref, extra = self.lanes[0], 0.0 if self.sine is None else abs(self.sine[0])
        lo, hi = -self.width / 2 - margin - extra, (self.n - 0.5) * self.width + margin + extra
        return np.array([StraightLane.position(ref, s, r) for r in (lo, hi) for s in (0.0, self.length)])

    def coordinates(self, gx, gy, pose, q_offset: float):
        """(q + q_offset, t_local, t_whole, turn) of the car-frame ground points (gx, gy) seen
        from ``pose``; t = t_local + t_whole, t_whole a whole number of periods (kept in
        float64); turn: None here, the lane's direction is the same everywhere."""
        ref = self.lanes[0]
        a, b, c = _frame_coefficients(pose, ref.start, ref.direction)
        t_whole = math.floor(c / STRIPE_SPACING)
        t = _affine(gx, gy, (a / STRIPE_SPACING, b / STRIPE_SPACING, c / STRIPE_SPACING - t_whole))
        a, b, c = _frame_coefficients(pose, ref.start, ref.direction_lateral)
        q = _affine(gx, gy, (a / self.width, b / self.width, c / self.width + q_offset))
        if self.sine is not None:
            amplitude, pulsation, phase = self.sine
            # SineLane: lateral offset amplitude * sin(pulsation * s + phase), s = (t + t_whole) periods
            wave = np.sin(t * np.float32(pulsation * STRIPE_SPACING)
                          + np.float32(phase + pulsation * STRIPE_SPACING * t_whole))
            q -= np.float32(amplitude / self.width) * wave
        return q, t, t_whole, None

    def heading_at_ego(self, pose) -> float:
        return self.heading


class _ArcGroup(_LaneGroup):
    """Concentric ``CircularLane``s with one centre, direction and phase range."""

    def __init__(self, lanes, station_offset):
        super().__init__(lanes, station_offset)
        ref = lanes[0]
        self.centre, self.radius = np.asarray(ref.center, float), float(ref.radius)
        self.start_phase, self.direction = float(ref.start_phase), float(ref.direction)

    def _lane_scale(self, lane) -> float:
        return float(lane.radius) / float(self.lanes[0].radius)

    def _ego_angle(self, pose) -> float:
        return math.atan2(pose[1] - self.centre[1], pose[0] - self.centre[0])

    def coordinates(self, gx, gy, pose, q_offset: float):
        # Coordinates about the centre in a frame whose -x axis points at the ego, so that the
        # visible points have angles near pi, away from cv2.phase's wrap at 0; its error there
        # (1e-5 rad within 0.2 rad of the ego) is far below a pixel's footprint.
        alpha = self._ego_angle(pose)
        x = _affine(gx, gy, _frame_coefficients(pose, self.centre, (-math.cos(alpha), -math.sin(alpha))))
        y = _affine(gx, gy, _frame_coefficients(pose, self.centre, (math.sin(alpha), -math.cos(alpha))))
        rho = cv2.magnitude(x, y)
        angle = cv2.phase(x, y)                           # pi at the ego
        offset = (alpha - self.start_phase + math.pi) % (2 * math.pi) - 2 * math.pi   # highway-env's wrap, - pi
        scale = self.direction * self.radius / STRIPE_SPACING
        t_whole = math.floor(offset * scale)
        t = cv2.addWeighted(angle, scale, angle, 0.0, offset * scale - t_whole)
        q = cv2.addWeighted(rho, -self.direction / self.width, rho, 0.0,
                            self.direction * self.radius / self.width + q_offset)
        # (cos, sin) of the polar angle from the ego's, by which the lane has turned there
        inverse = np.reciprocal(rho)
        turn = (cv2.multiply(x, inverse, scale=-1.0), cv2.multiply(y, inverse, scale=-1.0))
        return q, t, t_whole, turn

    def heading_at_ego(self, pose) -> float:
        return self._ego_angle(pose) + self.direction * math.pi / 2


def _groupable(a, b) -> bool:
    """Can lane b share lane a's local frame (same kind, width, extent; parallel or concentric)?"""
    if type(a) is not type(b) or abs(a.width - b.width) > 1e-9:
        return False
    if isinstance(a, CircularLane):
        return (np.allclose(a.center, b.center) and a.direction == b.direction
                and abs(a.start_phase - b.start_phase) < 1e-9 and abs(a.end_phase - b.end_phase) < 1e-9)
    same = np.allclose(a.direction, b.direction, atol=1e-9) and abs(a.length - b.length) < 1e-6
    if isinstance(a, SineLane):
        same = same and (a.amplitude, a.pulsation, a.phase) == (b.amplitude, b.pulsation, b.phase)
    return same and abs(float(np.dot(b.start - a.start, a.direction))) < 1e-6


def _lateral_offset(ref, lane) -> float:
    if isinstance(ref, CircularLane):
        return ref.direction * (ref.radius - lane.radius)
    return float(np.dot(lane.start - ref.start, ref.direction_lateral))


def build_groups(lanes: list, station_offset: float = 0.0, edge=None) -> list[_LaneGroup]:
    """Lane groups of one network edge: one group when its lanes are adjacent lanes of one
    frame (highway-env's and the course's roads), else one group per lane."""
    kinds = {StraightLane: _StraightGroup, SineLane: _StraightGroup, CircularLane: _ArcGroup}
    for lane in lanes:
        if type(lane) not in kinds:
            raise NotImplementedError(f"DashcamRenderer draws StraightLane, SineLane and CircularLane lanes; "
                                      f"edge {edge} has a {type(lane).__name__}")
    if isinstance(lanes[0], CircularLane) or all(isinstance(lane, StraightLane) for lane in lanes):
        ordered = sorted(lanes, key=lambda lane: _lateral_offset(lanes[0], lane))
        offsets = [_lateral_offset(ordered[0], lane) / ordered[0].width for lane in ordered]
        if all(_groupable(ordered[0], lane) for lane in ordered) and np.allclose(offsets, range(len(ordered))):
            return [kinds[type(lanes[0])](ordered, station_offset)]
    return [kinds[type(lane)]([lane], station_offset) for lane in lanes]


# -- the renderer -------------------------------------------------------------------------------
DEFAULT_CAMERA, DEFAULT_LIGHTING = Camera(), Lighting()


class _Footprints(NamedTuple):
    """Where one lane group's pixels fall on it and how big they are: lateral (in lanes from the
    outer shoulder edge) and along (t in periods, plus the whole periods ``t_whole``), the half
    footprints across (``half_q``) and along (``half_t``), their reciprocal widths, and the
    footprints' edges across (``plus``, ``minus``)."""

    lateral: np.ndarray
    t: np.ndarray
    t_whole: float
    half_q: np.ndarray
    inv_q: np.ndarray
    half_t: np.ndarray
    inv_t: np.ndarray
    plus: np.ndarray
    minus: np.ndarray


class DashcamRenderer:
    """Dashcam frames of a highway-env road seen from its ego vehicle (notebook 01).

    ``render(road, ego)`` -> (H, W, 3) uint8 RGB; ``render(road, ego, labels=True)`` ->
    (frame, (H, W) uint8 class map), codes index ``CLASSES``. ``road`` is a highway-env
    ``Road`` (``.network``, ``.vehicles``, ``.objects``); every vehicle and object but
    ``ego`` is drawn as a box. A vehicle keeps the colour it gets when first seen; colours
    come from a ``seed``-ed shuffle of ``PALETTE``, so the same seed and the same sequence of
    states give the same frames.
    """

    def __init__(self, camera: Camera = DEFAULT_CAMERA, lighting: Lighting = DEFAULT_LIGHTING, bonnet: bool = False,
                 seed: int = 0, *, shoulder_width_m: float = 1.5, vehicle_height_m: float = 1.5,
                 max_distance_m: float = 400.0, tail_lights: bool = True):
        if not isinstance(camera, Camera):
            raise TypeError(f"camera: expected a Camera, got {type(camera).__name__}")
        if not isinstance(lighting, Lighting):
            raise TypeError(f"lighting: expected a Lighting, got {type(lighting).__name__}")
        for name, value in (("shoulder_width_m", shoulder_width_m), ("vehicle_height_m", vehicle_height_m),
                            ("max_distance_m", max_distance_m)):
            if not (np.isfinite(value) and value > 0):
                raise LightingError(f"DashcamRenderer {name}={value}: must be a number > 0 (m)")
        self.camera, self.lighting, self.bonnet, self.seed = camera, lighting, bool(bonnet), seed
        self.shoulder_width_m, self.vehicle_height_m = float(shoulder_width_m), float(vehicle_height_m)
        self.max_distance_m, self.tail_lights = float(max_distance_m), bool(tail_lights)
        self._colours: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._held: dict = {}
        self._rng = np.random.default_rng(seed)
        self._palette_queue: list[int] = []
        self._networks: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._build_ground_tables()
        self._build_sky()
        self._build_bonnet()

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return self.camera.height, self.camera.width, 3

    def reset(self, seed: int | None = None) -> None:
        """Forget the vehicles' colours and re-seed their palette (the env calls this at every
        reset, so the same seed gives the same frames whatever ran before)."""
        self._colours = weakref.WeakKeyDictionary()
        self._held = {}
        self._rng = np.random.default_rng(self.seed if seed is None else [self.seed, seed])
        self._palette_queue = []

    # -- precomputed tables --------------------------------------------------------------
    def _build_ground_tables(self) -> None:
        """Per pixel of the rows that see ground: ground point, footprint, ground fraction, fog."""
        cam = self.camera
        f, h, theta = cam.focal_px, cam.mount_height_m, math.radians(cam.pitch_deg)
        rows = np.arange(cam.height, dtype=float)
        ground = np.clip(rows + 0.5 - cam.horizon_row, 0.0, 1.0)      # fraction of each row below the horizon
        self._r0 = r0 = int(np.argmax(ground > 1e-6))
        v = (np.maximum(cam.horizon_row, rows - 0.5) + rows + 0.5)[r0:] / 2    # middle of the row's ground part
        a, b = np.meshgrid((v - cam.cy) / f, (np.arange(cam.width) - cam.cx) / f, indexing="ij")
        denom = math.sin(theta) + a * math.cos(theta)                  # > 0 below the horizon
        gx = cam.forward_offset_m + h * (math.cos(theta) - a * math.sin(theta)) / denom
        gy = h * b / denom
        # footprint of a pixel along car x and car y: |dG/du| + |dG/dv| (the analytic Jacobian)
        self._ex = (h / (f * denom ** 2)).astype(np.float32)
        self._ey = (h / (f * denom) + h * np.abs(b) * math.cos(theta) / (f * denom ** 2)).astype(np.float32)
        self._gx, self._gy = gx.astype(np.float32), gy.astype(np.float32)
        self._ex_row_max, self._ey_row_max = self._ex.max(axis=1), self._ey.max(axis=1)
        g = np.repeat(ground[r0:, None], cam.width, axis=1)
        distance = np.hypot(gx - cam.forward_offset_m, gy)
        fog = np.clip(distance / FOG_DISTANCE_M, 0.0, 1.0) ** 2
        self._ground_fraction = g.astype(np.float32)
        weight = g * (1 - fog) * self._headlights(gx, gy)
        self._ground_weight = weight.astype(np.float32)
        _, sky_horizon, haze = self.lighting.sky_colours()
        surfaces = np.stack([self.lighting.lit(c) for c in (GRASS_RGB, SHOULDER_RGB, ASPHALT_RGB, MARKING_RGB)])
        self._grass = surfaces[0]
        self._deltas = np.ascontiguousarray((surfaces[1:] - surfaces[0]).T)       # (3 channels, 3 layers)
        base = (g * fog)[None] * haze[:, None, None] + (1 - g)[None] * sky_horizon[:, None, None]
        self._base = base.astype(np.float32)                                      # (3, rows, W) planar
        self._base_grass = (base + weight[None] * self._grass[:, None, None]).astype(np.float32)
        far, near_x = self.max_distance_m, float(gx[-1].min()) - 1.0
        tan_half = math.tan(math.radians(cam.hfov_deg) / 2)
        self._view_car = [(near_x, -3.0), (near_x, 3.0), (far, far * tan_half + 3), (far, -far * tan_half - 3)]

    def _headlights(self, gx, gy) -> np.ndarray:
        """Ground light relative to the ambient: 1, plus the ego's headlight pool at night."""
        if self.lighting.time_of_day != "night":
            return np.ones_like(gx)
        ahead = np.maximum(gx - 2.5, 0.0)
        beam = np.exp(-(gy / (1.6 + 0.12 * ahead)) ** 2) * np.exp(-((ahead - 18.0) / 28.0) ** 2)
        return 1.0 + HEADLIGHT_GAIN * beam / self.lighting.scene_brightness

    def _build_sky(self) -> None:
        """The sky: a gradient by elevation, from the horizon colour up to the zenith colour."""
        cam = self.camera
        top, horizon, _ = self.lighting.sky_colours()
        elevation = np.degrees(np.arctan((cam.horizon_row - np.arange(cam.height)) / cam.focal_px))
        t = np.clip(elevation / 25.0, 0.0, 1.0) ** 0.7
        colours = np.clip(np.rint(horizon[None] + t[:, None] * (top - horizon)[None]), 0, 255).astype(np.uint8)
        self._sky = np.ascontiguousarray(np.repeat(colours[:, None], cam.width, axis=1))

    def _build_bonnet(self) -> None:
        """The ego's bonnet: its top surface seen from the camera, precomputed as alpha and colour."""
        self._bonnet_top = None
        if not self.bonnet:
            return
        cam = self.camera
        y = np.linspace(-0.9, 0.9, 13)
        front = np.stack([np.full_like(y, 2.45), y, 0.95 + 0.06 * (1 - (y / 0.9) ** 2)], axis=1)
        back = np.array([[cam.forward_offset_m + 0.3, 0.9, 1.05], [cam.forward_offset_m + 0.3, -0.9, 1.05]])
        polygon = _clip_near(cam.car_to_camera(np.vstack([front, back])), NEAR_M)
        mask = np.zeros((cam.height, cam.width), np.uint8)
        if polygon is not None:
            cv2.fillPoly(mask, [_pixels(cam, polygon)], 255, cv2.LINE_AA, 4)
        rows = np.flatnonzero(mask.any(axis=1))
        if rows.size == 0:
            return
        top = self._bonnet_top = int(rows[0])
        alpha = mask[top:].astype(np.float32)[..., None] / 255
        shade = np.linspace(1.1, 0.75, cam.height - top, dtype=np.float32)[:, None, None]
        self._bonnet_keep = 1 - alpha
        self._bonnet_rgb = self.lighting.lit(BONNET_RGB) * shade * alpha
        self._bonnet_label = mask[top:] >= 128

    # -- per frame -----------------------------------------------------------------------
    def render(self, road, ego, labels: bool = False, shift_m: float = 0.0):
        """The ego's dashcam frame of ``road``; with ``labels``, also its class map. ``shift_m``
        moves the camera sideways (+ = right) at the same instant: NVIDIA's side cameras."""
        x, y, heading = pose_of(ego)
        pose = (x - shift_m * np.sin(heading), y + shift_m * np.cos(heading), heading)
        layers = self._road_layers(road.network, pose)
        frame = self._compose(layers)
        label_map = self._ground_labels(layers) if labels else None
        self._draw_vehicles(frame, label_map, road, ego, pose)
        if self._bonnet_top is not None:
            top = self._bonnet_top
            frame[top:] = cv2.convertScaleAbs(frame[top:] * self._bonnet_keep + self._bonnet_rgb)
            if label_map is not None:
                label_map[top:][self._bonnet_label] = BONNET
        return (frame, label_map) if labels else frame

    def _road_layers(self, network, pose) -> dict:
        """Coverage (0..1) of shoulder, asphalt and lines per ground pixel, and the shade."""
        shape = self._gx.shape
        layers = {name: np.zeros(shape, np.float32) for name in ("shoulder", "road", "marking")}
        layers["shade"] = np.ones(shape, np.float32) if self.lighting.has_shadows else None
        for group, (top, bottom) in self._groups_in_view(network, pose):
            self._draw_group(group, pose, slice(top - self._r0, bottom - self._r0), layers)
        for name in ("shoulder", "road", "marking"):      # overlapping groups add up; joints sum to 1
            cv2.threshold(layers[name], 1.0, 0.0, cv2.THRESH_TRUNC, dst=layers[name])
        return layers

    def _draw_group(self, group: _LaneGroup, pose, rows: slice, layers: dict) -> None:
        """Add one lane group's coverage to the layers, on the rows where it can be seen."""
        n, edge = group.n, self.shoulder_width_m / group.width
        # lateral in lanes from the outer shoulder edge (road on [edge, edge + n]); longitudinal
        # in periods, t_local + t_whole
        lateral, t, t_whole, turn = group.coordinates(self._gx[rows], self._gy[rows], pose, 0.5 + edge)
        half_q, half_t, reach = self._half_footprints(group, pose, rows, turn)
        inv_q, inv_t = np.reciprocal(half_q + half_q), np.reciprocal(half_t + half_t)
        plus, minus = lateral + half_q, lateral - half_q
        shoulder = _box(plus, minus, n + 2 * edge, inv_q)
        road = _box(plus - np.float32(edge), minus - np.float32(edge), n, inv_q)
        fp = _Footprints(lateral, t, t_whole, half_q, inv_q, half_t, inv_t, plus, minus)
        marking = self._marking_coverage(group, fp, edge)
        ends = self._along_coverage(group, t, t_whole, half_t, inv_t, reach)
        if ends is not None:                              # rows that see an end of the group
            part, along = ends
            for cov in (road, shoulder, marking):
                cov[part] *= along
        for name, cov in (("road", road), ("shoulder", shoulder), ("marking", marking)):
            layers[name][rows] += cov
        if layers["shade"] is not None:
            self._add_shadows(group, layers["shade"][rows], fp, ends)

    def _half_footprints(self, group, pose, rows: slice, turn):
        """Half the pixel footprints across (in lanes) and along (in periods) the lane, and
        per row a bound of the latter. The lane is rotated by rel from the car's heading (on
        an arc, by rel plus the turn to each pixel); across it a footprint spans about
        |cos rel| (its car-y extent) + |sin rel| (its car-x extent), along it the converse."""
        ex, ey = self._ex[rows], self._ey[rows]
        rel = (group.heading_at_ego(pose) - pose[2] + math.pi) % (2 * math.pi) - math.pi
        if turn is None:
            c, s = abs(math.cos(rel)), abs(math.sin(rel))
            half_q = cv2.addWeighted(ey, 0.5 * c / group.width, ex, 0.5 * s / group.width, 0.0)
            half_t = cv2.addWeighted(ex, 0.5 * c / STRIPE_SPACING, ey, 0.5 * s / STRIPE_SPACING, 0.0)
        else:
            cos_turn, sin_turn = turn
            c = np.abs(cv2.addWeighted(cos_turn, math.cos(rel), sin_turn, -math.sin(rel), 0.0))
            s = np.abs(cv2.addWeighted(cos_turn, math.sin(rel), sin_turn, math.cos(rel), 0.0))
            half_q = cv2.addWeighted(ey * c, 0.5 / group.width, ex * s, 0.5 / group.width, 0.0)
            half_t = cv2.addWeighted(ex * c, 0.5 / STRIPE_SPACING, ey * s, 0.5 / STRIPE_SPACING, 0.0)
            c = s = 1.0
        reach = (c * self._ex_row_max[rows] + s * self._ey_row_max[rows]) * (0.5 / STRIPE_SPACING)
        return half_q, half_t, reach

    def _along_coverage(self, group, t, t_whole, half_t, inv_t, reach):
        """(rows, coverage) of the group's extent [0, length] along the lane on the rows where
        a footprint (half length at most ``reach`` per row) can reach past an end, or None."""
        # a row sees a straight line on the ground, along which t (a projection or an angle
        # about the arc's centre) is monotonic: its extremes are at the first and last column
        first, last = t[:, 0], t[:, -1]
        low, high = np.minimum(first, last) + t_whole, np.maximum(first, last) + t_whole
        end = group.length / STRIPE_SPACING
        outside = np.flatnonzero((low - reach < 0.0) | (high + reach > end))
        if outside.size == 0:
            return None
        part = slice(int(outside[0]), int(outside[-1]) + 1)
        shift = np.float32(t_whole)
        return part, _box(t[part] + half_t[part] + shift, t[part] - half_t[part] + shift, end, inv_t[part])

    @staticmethod
    def _marking_coverage(group, fp: _Footprints, edge: float):
        """Coverage of the nearest boundary's line: its stripe across, its dashes along."""
        lateral, t, t_whole, half_q, inv_q, half_t, inv_t = fp[:7]
        k_frac = lateral + np.float32(1.5 - edge)              # boundary k at k + 1.5
        k1 = np.floor(k_frac)                                  # nearest boundary + 1
        k_frac -= k1
        k_frac -= np.float32(0.5)
        distance = np.abs(k_frac)                              # in lanes
        stripe = STRIPE_WIDTH / group.width
        distance += np.float32(stripe / 2)                     # stripe [-w/2, w/2] -> [0, w]
        cov = _trunc(distance + half_q, stripe)
        cov -= _relu(_trunc(distance - half_q, stripe))
        cov *= inv_q
        index = cv2.add(k1, 0.0, dtype=cv2.CV_8U)              # saturated: the LUTs give none past the road
        code = cv2.LUT(index, group.code_lut)                   # -1 none, 0 striped, 1 solid (+1 if no dashes)
        if group.has_dashes:
            if group.uniform_scale:                             # t_whole is whole periods: the phase is t's
                periods = t
            else:
                periods = (t + np.float32(t_whole)) * cv2.LUT(index, group.scale_lut)
                periods -= np.floor(periods)
            weight = _dash_cumulative(periods + half_t)
            weight -= _dash_cumulative(periods - half_t)
            weight *= inv_t
            weight += code                                      # none: <= 0, striped: dash, solid: >= 1
            _relu(_trunc(weight, 1.0), out=weight)
        else:
            weight = _relu(_trunc(code, 1.0))
        cov *= weight
        return cov

    def _add_shadows(self, group, shade, fp: _Footprints, along) -> None:
        """Darken the ground under the shadow bands of this group's stretch of road."""
        light, half_t, inv_t, inv_q, plus, minus = self.lighting, fp.half_t, fp.inv_t, fp.inv_q, fp.plus, fp.minus
        t = fp.t + np.float32(fp.t_whole)                    # absolute, in periods
        margin = 4.0 / group.width                           # bands reach 4 m past the shoulders
        across = _box(plus + np.float32(margin), minus + np.float32(margin),
                      group.n + 2 * (self.shoulder_width_m / group.width + margin), inv_q)
        spacing, (lo, hi) = light.shadow_spacing_m / STRIPE_SPACING, light.shadow_length_m
        station = t + np.float32(group.station_offset / STRIPE_SPACING)
        cells = np.floor(station * np.float32(1 / spacing))
        local = station - cells * np.float32(spacing)
        u_start, u_length, u_present = _hash_uniforms(cells, light.shadow_seed)
        start = u_start * np.float32((light.shadow_spacing_m - hi) / STRIPE_SPACING)
        length = np.float32(lo / STRIPE_SPACING) + u_length * np.float32((hi - lo) / STRIPE_SPACING)
        plus_t, minus_t = local - start, local - start     # footprint relative to the band's start
        plus_t += half_t
        minus_t -= half_t
        band = np.minimum(_relu(plus_t), length)
        band -= np.minimum(_relu(minus_t), length)
        band *= inv_t
        band *= (u_present < light.shadows)
        band *= across
        if along is not None:
            band[along[0]] *= along[1]
        np.minimum(shade, 1 - np.float32(light.shadow_strength) * band, out=shade)

    def _compose(self, layers: dict) -> np.ndarray:
        """Blend the layers (grass < shoulder < asphalt < marking, then haze and sky) to RGB."""
        if layers["shade"] is None:
            weight, base = self._ground_weight, self._base_grass
        else:
            weight = self._ground_weight * layers["shade"]
            base = self._base + weight[None] * self._grass[:, None, None]
        stacked = np.empty((3, *weight.shape), np.float32)      # shoulder, road, marking weights
        mark = np.multiply(layers["marking"], weight, out=stacked[2])
        rest = weight - mark
        road = np.multiply(layers["road"], rest, out=stacked[1])
        rest -= road
        np.multiply(layers["shoulder"], rest, out=stacked[0])
        planes = (self._deltas @ stacked.reshape(3, -1)).reshape(base.shape)
        planes += base
        frame = np.empty(self.frame_shape, np.uint8)
        frame[:self._r0] = self._sky[:self._r0]
        frame[self._r0:] = cv2.merge([cv2.convertScaleAbs(p) for p in planes])
        return frame

    def _ground_labels(self, layers: dict) -> np.ndarray:
        label_map = np.full(self.frame_shape[:2], SKY, np.uint8)
        ground = label_map[self._r0:]
        ground[:] = GRASS
        ground[layers["shoulder"] >= 0.5] = SHOULDER
        ground[layers["road"] >= 0.5] = ROAD
        ground[layers["marking"] >= 0.5] = MARKING
        ground[self._ground_fraction < 0.5] = SKY
        return label_map

    # -- which lanes are in view -----------------------------------------------------------
    def _groups_in_view(self, network, pose) -> list:
        """(group, (top, bottom) image rows it may cover) for the lane groups the camera sees."""
        ex, ey, heading = pose
        c, s = math.cos(heading), math.sin(heading)
        xs = [ex + x * c - y * s for x, y in self._view_car]        # the view's corners in the world
        ys = [ey + x * s + y * c for x, y in self._view_car]
        lo_x, lo_y, hi_x, hi_y = min(xs), min(ys), max(xs), max(ys)
        cache = self._network_cache(network)
        if hasattr(network, "segments") and hasattr(network, "candidate_segments"):
            edges = [network.segments[k] for k in network.candidate_segments((lo_x + hi_x) / 2,
                                                                           margin=(hi_x - lo_x) / 2)]
        else:
            edges = [(a, b) for a, ends in network.graph.items() for b in ends]
        to_camera = None
        visible = []
        for edge in edges:
            for group, outline, (box_lo_x, box_lo_y, box_hi_x, box_hi_y) in self._edge_groups(network, cache, edge):
                if box_lo_x <= hi_x and box_lo_y <= hi_y and box_hi_x >= lo_x and box_hi_y >= lo_y:
                    if to_camera is None:
                        to_camera = self._ground_to_camera(pose)
                    band = self._row_band(outline @ to_camera)
                    if band is not None:
                        visible.append((group, band))
        return visible

    def _ground_to_camera(self, pose) -> np.ndarray:
        """(3, 3) M with camera coordinates = [x, y, 1] @ M for world ground points (x, y)."""
        cam = self.camera
        ex, ey, heading = pose
        c, s = math.cos(heading), math.sin(heading)
        to_car = np.array([[c, -s, 0.0], [s, c, 0.0], [-c * ex - s * ey, s * ex - c * ey, 0.0]])
        to_car[2] -= cam.position                        # relative to the camera, z = -height
        return to_car @ cam.rotation.T

    def _network_cache(self, network) -> dict:
        try:
            return self._networks.setdefault(network, {})
        except TypeError:                     # not weak-referenceable: no cache across frames
            return {}

    def _edge_groups(self, network, cache: dict, edge) -> list:
        """The lane groups of one edge with their outlines and boxes, built once per edge."""
        lanes = network.graph[edge[0]][edge[1]]
        cached = cache.get(edge)
        if cached is None or cached[0] is not lanes or cached[1] != len(lanes):
            offset = 0.0
            if hasattr(network, "stations") and edge in getattr(network, "segments", ()):
                offset = float(network.stations[network.segments.index(edge)])
            entries = []
            for group in build_groups(list(lanes), offset, edge):
                outline = group.outline(self.shoulder_width_m + 4.0)
                box = (*outline.min(axis=0).tolist(), *outline.max(axis=0).tolist())
                entries.append((group, np.column_stack([outline, np.ones(len(outline))]), box))
            cached = cache[edge] = (lanes, len(lanes), entries)
        return cached[2]

    def _row_band(self, points: np.ndarray):
        """Image rows (top, bottom) that the ground inside an outline (camera coordinates) can
        cover, or None. Ground points near the camera plane project far below the image."""
        cam = self.camera
        depth = points[:, 2]
        ahead = depth > 0.05
        count = int(np.count_nonzero(ahead))
        if count == 0:
            return None
        every = count == len(depth)
        if not every:
            points, depth = points[ahead], depth[ahead]
        uv = points[:, :2] / depth[:, None]
        (u_min, v_min), (u_max, v_max) = uv.min(axis=0).tolist(), uv.max(axis=0).tolist()
        f = cam.focal_px
        if every and (cam.cx + f * u_max < -2 or cam.cx + f * u_min > cam.width + 1):
            return None
        top = max(self._r0, math.floor(cam.cy + f * v_min) - 1)
        bottom = cam.height if not every else min(cam.height, math.ceil(cam.cy + f * v_max) + 2)
        return (top, bottom) if top < bottom else None

    # -- vehicles --------------------------------------------------------------------------
    def colour_of(self, vehicle) -> tuple[int, int, int]:
        """The paint of a vehicle: given when it is first seen, from the seeded palette shuffle."""
        try:
            colour = self._colours.get(vehicle)
        except TypeError:                  # not weak-referenceable or unhashable: held by identity
            colour = self._held.get(id(vehicle), (None, None))
            colour = colour[1] if colour[0] is vehicle else None
        if colour is None:
            if not self._palette_queue:
                self._palette_queue = [int(i) for i in self._rng.permutation(len(PALETTE))]
            colour = PALETTE[self._palette_queue.pop(0)]
            try:
                self._colours[vehicle] = colour
            except TypeError:
                self._held[id(vehicle)] = (vehicle, colour)
        return colour

    def _draw_vehicles(self, frame, label_map, road, ego, pose) -> None:
        """Every vehicle and object but the ego, as shaded boxes, far to near."""
        others = [v for v in road.vehicles if v is not ego] + list(getattr(road, "objects", ()))
        boxes = _Boxes.in_view(others, self.vehicle_height_m, pose, self.camera, self.max_distance_m)
        if boxes is None:
            return
        paints = self.lighting.lit([self.colour_of(others[i]) for i in boxes.index])
        night = self.lighting.time_of_day == "night"            # tail lights glow at night
        light_rgb = TAIL_LIGHT_RGB if night else self.lighting.lit(TAIL_LIGHT_RGB)
        lights = boxes.distance < TAIL_LIGHT_RANGE_M if self.tail_lights else np.zeros(len(paints), bool)
        for pixels, colour in boxes.polygons(paints, light_rgb, lights):
            self._fill(frame, label_map, pixels, colour)

    @staticmethod
    def _fill(frame, label_map, pixels, colour) -> None:
        cv2.fillConvexPoly(frame, pixels, colour, cv2.LINE_AA, 4)
        if label_map is not None:
            cv2.fillConvexPoly(label_map, pixels, VEHICLE, cv2.LINE_8, 4)


# The 16 points of a box, as multiples of (L/2, W/2, H) plus an x offset in m: corners
# c = 4 ix + 2 iy + iz at x = (2 ix - 1) L/2 (rear, front), y = (2 iy - 1) W/2 (left, right),
# z = iz H; then two tail-light quads just behind the rear face.
_TAIL_LIGHTS = [(y, z) for y0, y1 in ((-0.9, -0.55), (0.55, 0.9)) for y, z in ((y0, 0.5), (y1, 0.5), (y1, 0.63), (y0, 0.63))]
_POINTS = np.array([(2 * ix - 1, 2 * iy - 1, iz, 0.0) for ix in (0, 1) for iy in (0, 1) for iz in (0, 1)]
                   + [(-1, y, z, -0.02) for y, z in _TAIL_LIGHTS], float)
# faces rear, front, left, right, top: cycles of corners, and outward normals
_POINT_BASIS = np.stack([np.ones(len(_POINTS)), _POINTS[:, 0], _POINTS[:, 3], _POINTS[:, 1]])   # (4, 16)
_FACE_CORNERS = np.array([(0, 2, 3, 1), (4, 6, 7, 5), (0, 4, 5, 1), (2, 6, 7, 3), (1, 3, 7, 5)])
_FACE_NORMALS = np.array([(-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, 1)], float)
_REAR = 0
_POLYGON_CORNERS = np.vstack([_FACE_CORNERS, np.arange(8, 16).reshape(2, 4)])    # 5 faces, 2 tail lights


class _Boxes:
    """The boxes of the vehicles in view: camera coordinates, pixels, visible faces (vectorised)."""

    @classmethod
    def in_view(cls, vehicles, height, pose, camera: Camera, max_distance):
        if not vehicles:
            return None
        data = np.array([(v.position[0], v.position[1], v.heading, v.LENGTH, v.WIDTH) for v in vehicles], float)
        ex, ey, heading = pose
        c, s = math.cos(heading), math.sin(heading)
        dx, dy = data[:, 0] - ex, data[:, 1] - ey
        x, y = c * dx + s * dy, c * dy - s * dx                     # centres in the car frame
        ahead = x - camera.forward_offset_m
        reach = 0.5 * np.hypot(data[:, 3], data[:, 4])
        tan_half = math.tan(math.radians(camera.hfov_deg) / 2)
        keep = (ahead > -reach) & (ahead < max_distance) & (np.abs(y) < (ahead + reach) * tan_half + reach + 1.0)
        index = np.flatnonzero(keep)
        if index.size == 0:
            return None
        return cls(index, x[index], y[index], data[index, 2] - heading, data[index, 3], data[index, 4], height, camera)

    def __init__(self, index, x, y, relative_heading, length, width, height, camera: Camera):
        self.index, self.camera = index, camera
        cr, sr = np.cos(relative_heading), np.sin(relative_heading)
        half_l, half_w = length / 2, width / 2
        x0 = x - camera.forward_offset_m                                       # relative to the camera
        # car-frame point = centre + R(rel) (x_mult L/2 + x_offset, y_mult W/2), linear in these
        params = np.array([x0, cr * half_l, cr, -sr * half_w, y, sr * half_l, sr, cr * half_w, np.ones_like(x)]).T
        self._xyz = xyz = (params @ _box_projection(camera, height)).reshape(-1, 3, 16)   # f x, f down, depth
        uv = xyz[:, :2] / np.maximum(xyz[:, 2], NEAR_M)[:, None]
        uv += self._centre(camera)
        pixels = np.rint(uv, out=uv).astype(np.int32).transpose(0, 2, 1)       # (M, 16, 2), 1/16 px (shift=4)
        self.polygon_pixels = np.ascontiguousarray(pixels[:, _POLYGON_CORNERS])  # (M, 7, 4, 2)
        self.clipped = np.zeros((len(x), 7), bool)                              # faces across the near plane
        if xyz[:, 2, :8].min() < NEAR_M:
            self.clipped[:, :5] = (xyz[:, 2, _FACE_CORNERS] < NEAR_M).any(axis=-1)
        # back-face culling: where the camera is in each box's own frame decides which faces it sees
        along, across = cr * x0 + sr * y, sr * x0 - cr * y
        self.visible = np.array([along > half_l, along < -half_l, across < -half_w, across > half_w,
                                 np.full(len(x), camera.mount_height_m > height)]).T
        self.cos_sin = cr, sr
        self.distance = np.hypot(x0, y)

    @staticmethod
    def _centre(camera: Camera) -> np.ndarray:
        return np.array([[camera.cx * 16], [camera.cy * 16]])

    def far_to_near(self) -> np.ndarray:
        return np.argsort(-self.distance, kind="stable")

    def polygons(self, paints, light_rgb, lights) -> list:
        """(pixels, RGB) to fill, in drawing order: far to near, per box its visible faces in
        its shaded paint, then its two tail lights where ``lights`` and the rear face shows."""
        m = len(self.index)
        draw = np.empty((m, 7), bool)
        draw[:, :5] = self.visible
        draw[:, 5:] = (lights & self.visible[:, _REAR] & ~self.clipped[:, _REAR])[:, None]
        rgb = np.empty((m, 7, 3))
        rgb[:, :5] = paints[:, None, :] * self.shades()[..., None]
        rgb[:, 5:] = light_rgb
        order = self.far_to_near()
        rows, kinds = np.nonzero(draw[order])
        boxes = order[rows]
        pixels = list(self.polygon_pixels[boxes, kinds])
        for i in np.flatnonzero(self.clipped[boxes, kinds]):        # clip the face in 3D, then project
            polygon = _clip_near(self._xyz[boxes[i]][:, _FACE_CORNERS[kinds[i]]].T, NEAR_M)
            pixels[i] = None if polygon is None else \
                np.rint(polygon[:, :2] / polygon[:, 2:] + self._centre(self.camera).T).astype(np.int32)
        return [(p, c) for p, c in zip(pixels, rgb[boxes, kinds].tolist()) if p is not None]

    def shades(self) -> np.ndarray:
        """(M, 5) Lambert shading of each face by its orientation in the ego's frame."""
        c, s = self.cos_sin
        return AMBIENT + DIFFUSE * np.maximum(np.array([c, s, np.ones_like(c)]).T @ _FACE_LIGHT, 0.0)


# normal . LIGHT_CAR of the faces of a box turned by (cos, sin) = [cos, sin, 1] @ _FACE_LIGHT
_FACE_LIGHT = np.stack([_FACE_NORMALS[:, 0] * LIGHT_CAR[0] + _FACE_NORMALS[:, 1] * LIGHT_CAR[1],
                        _FACE_NORMALS[:, 0] * LIGHT_CAR[1] - _FACE_NORMALS[:, 1] * LIGHT_CAR[0],
                        _FACE_NORMALS[:, 2] * LIGHT_CAR[2]])


@functools.lru_cache(maxsize=16)
def _box_projection(camera: Camera, height: float) -> np.ndarray:
    """(9, 48) B: [f x | f down | depth] (camera coordinates, f the focal length in 1/16 px) of a
    box's 16 points = [x0, cr L/2, cr, -sr W/2, y, sr L/2, sr, cr W/2, 1] @ B."""
    st, ct = math.sin(math.radians(camera.pitch_deg)), math.cos(math.radians(camera.pitch_deg))
    z = height * _POINTS[:, 2] - camera.mount_height_m
    f = camera.focal_px * 16
    b = np.zeros((9, 48))
    b[4:8, :16] = f * _POINT_BASIS                                # x (right) = car y
    b[:4, 16:32], b[8, 16:32] = -st * f * _POINT_BASIS, -ct * f * z   # down
    b[:4, 32:], b[8, 32:] = ct * _POINT_BASIS, -st * z                # depth
    return b


def _clip_near(polygon: np.ndarray, near: float):
    """The part of a convex polygon (camera coordinates) at depth >= near (Sutherland-Hodgman)."""
    out = []
    for i in range(len(polygon)):
        a, b = polygon[i], polygon[(i + 1) % len(polygon)]
        if a[2] >= near:
            out.append(a)
        if (a[2] >= near) != (b[2] >= near):
            out.append(a + (near - a[2]) / (b[2] - a[2]) * (b - a))
    return np.array(out) if len(out) >= 3 else None


def _pixels(camera: Camera, polygon: np.ndarray) -> np.ndarray:
    """Camera-coordinate points -> int32 pixels with 4 bits of sub-pixel precision (cv2 shift=4)."""
    f = camera.focal_px * 16
    u = camera.cx * 16 + f * polygon[:, 0] / polygon[:, 2]
    v = camera.cy * 16 + f * polygon[:, 1] / polygon[:, 2]
    return np.rint(np.stack([u, v], axis=1)).astype(np.int32)
