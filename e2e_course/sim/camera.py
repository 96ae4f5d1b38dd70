"""A pinhole dashcam on the ego car, for the headless backend (notebook 01 teaches it).

Frames (world, car, camera), all in metres:

* world: highway-env's road plane. Heading 0 points along +x and +y is to the RIGHT of a car
  heading 0 (``StraightLane.direction_lateral = (-dy, dx)``: lateral + = right = higher lane
  index), so a positive heading turns clockwise on the map, i.e. to the right.
* car: origin at the car centre on the ground, x forward, y right, z up (the world frame
  rotated by the heading, plus height).
* camera: OpenCV's, x right, y down, z along the optical axis. The camera sits
  ``forward_offset_m`` ahead of the car centre, ``mount_height_m`` above the ground, pitched
  ``pitch_deg`` down; pixel (u, v) = (column, row), integer values at pixel centres, so the
  principal point of a W x H frame is ((W-1)/2, (H-1)/2) and a mirror of the scene about the
  car's axis is exactly ``np.fliplr`` of the frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import CourseError


class CameraError(CourseError, ValueError):
    """A camera setting outside its allowed range (the message names both)."""


@dataclass(frozen=True)
class Camera:
    """A pinhole camera looking ahead from the ego car (notebook 01).

    Defaults: a 200 x 88 frame (the paper's 200-wide input), 60 deg horizontal field of view
    (a dashcam's; it shows the ego lane and both neighbours), 1.4 m mounting height (behind a
    car's windscreen), 0.5 m ahead of the car centre, and 5.3 deg of pitch down, which puts
    the horizon on row ~27.4, so the first row that is all ground is row 28. The paper's crop,
    rows 22:88 (six rows above that row kept for the tops of far cars), gives 200 x 66; its
    bottom row sees the ground ~4.4 m ahead of the car centre, and the ego lane and both
    neighbours (+-6 m) are in the crop, several pixels wide, from there to past 80 m.
    """

    width: int = 200
    height: int = 88
    hfov_deg: float = 60.0
    mount_height_m: float = 1.4
    forward_offset_m: float = 0.5
    pitch_deg: float = 5.3

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise CameraError(f"{name}={value!r}: must be an integer >= 1 (pixels)")
        for name in ("hfov_deg", "mount_height_m", "forward_offset_m", "pitch_deg"):
            if not np.isfinite(getattr(self, name)):
                raise CameraError(f"{name}={getattr(self, name)!r}: must be a finite number")
        if not 0.0 < self.hfov_deg < 180.0:
            raise CameraError(f"hfov_deg={self.hfov_deg}: must be in (0, 180) degrees")
        if self.mount_height_m <= 0.0:
            raise CameraError(f"mount_height_m={self.mount_height_m}: must be > 0 m (above the ground)")
        lo, hi = self.pitch_range_deg
        if not lo <= self.pitch_deg <= hi:
            raise CameraError(f"pitch_deg={self.pitch_deg}: puts the horizon on row {self.horizon_row:.1f}, "
                              f"outside the image; allowed [{lo:.2f}, {hi:.2f}] deg for a {self.height}-row frame")

    # -- intrinsics ----------------------------------------------------------------------
    @property
    def focal_px(self) -> float:
        """Focal length in pixels: the image width spans the horizontal field of view."""
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2

    @property
    def K(self) -> np.ndarray:
        """The 3 x 3 intrinsic matrix (square pixels, no skew)."""
        f = self.focal_px
        return np.array([[f, 0.0, self.cx], [0.0, f, self.cy], [0.0, 0.0, 1.0]])

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2 * math.atan(0.5 * self.height / self.focal_px))

    @property
    def horizon_row(self) -> float:
        """Row (sub-pixel) of the horizon of a flat ground: cy - f tan(pitch)."""
        return self.cy - self.focal_px * math.tan(math.radians(self.pitch_deg))

    @property
    def first_ground_row(self) -> int:
        """The first row whose pixel centre sees the ground."""
        return math.floor(self.horizon_row) + 1

    @property
    def pitch_range_deg(self) -> tuple[float, float]:
        """Pitches that keep the horizon in the image with at least one ground row below it."""
        f = self.focal_px
        lo = math.degrees(math.atan((self.cy - (self.height - 2)) / f))
        hi = math.degrees(math.atan(self.cy / f))
        return lo, hi

    # -- extrinsics ----------------------------------------------------------------------
    @cached_property
    def rotation(self) -> np.ndarray:
        """Rows: the camera's x (right), y (down), z (optical axis) axes in the car frame."""
        s, c = math.sin(math.radians(self.pitch_deg)), math.cos(math.radians(self.pitch_deg))
        return np.array([[0.0, 1.0, 0.0], [-s, 0.0, -c], [c, 0.0, -s]])

    @property
    def position(self) -> np.ndarray:
        """The camera centre in the car frame."""
        return np.array([self.forward_offset_m, 0.0, self.mount_height_m])

    def car_to_camera(self, points_car) -> np.ndarray:
        """(N, 3) car-frame points -> (N, 3) camera coordinates (x right, y down, z depth)."""
        points = np.asarray(points_car, dtype=float).reshape(-1, 3)
        return (points - self.position) @ self.rotation.T

    # -- projection ----------------------------------------------------------------------
    def project(self, points_car) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) of car-frame points (N, 3) and a mask of the valid ones.

        Points at or behind the camera (depth <= 0) are rejected: mask False, pixels NaN.
        Valid points may still fall outside the image.
        """
        cam = self.car_to_camera(points_car)
        valid = cam[:, 2] > 1e-9
        depth = np.where(valid, cam[:, 2], np.nan)
        f = self.focal_px
        uv = np.stack([self.cx + f * cam[:, 0] / depth, self.cy + f * cam[:, 1] / depth], axis=1)
        return uv, valid

    def ground_point(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """Car-frame ground points (..., 3) seen at pixels (u, v), and a mask of the valid ones.

        Pixels at or above the horizon see no ground: mask False, points NaN. Scalars give a
        (3,) point and a bool.
        """
        u, v = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
        ray = self._ray_car(u, v)
        valid = ray[..., 2] < -1e-12
        t = np.where(valid, -self.mount_height_m / np.where(valid, ray[..., 2], -1.0), np.nan)
        points = self.position + t[..., None] * ray
        points[..., 2] = np.where(valid, 0.0, np.nan)
        return points, valid

    def _ray_car(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Car-frame direction (not normalised, camera depth 1) of the rays through (u, v)."""
        f = self.focal_px
        cam = np.stack([(u - self.cx) / f, (v - self.cy) / f, np.ones_like(u)], axis=-1)
        return cam @ self.rotation

    # -- crop ----------------------------------------------------------------------------
    def crop_rows(self, margin_above_horizon: int = 6, bottom: int | None = None) -> tuple[int, int]:
        """(top, bottom) rows of the pre-processing crop: from ``margin_above_horizon`` rows
        above the first ground row (tops of far cars) to ``bottom`` (default: the last row).

        With the default camera this is the paper's crop, (22, 88): 66 rows.
        """
        bottom = self.height if bottom is None else int(bottom)
        ground = self.first_ground_row
        if not 0 <= margin_above_horizon <= ground:
            raise CameraError(f"margin_above_horizon={margin_above_horizon}: must be in [0, {ground}] rows "
                              f"(the first ground row is {ground})")
        if not ground < bottom <= self.height:
            raise CameraError(f"bottom={bottom}: the crop would leave no road; must be in "
                              f"[{ground + 1}, {self.height}] (the first ground row is {ground})")
        return ground - margin_above_horizon, bottom


# -- world <-> car frame ------------------------------------------------------------------
def pose_of(vehicle) -> tuple[float, float, float]:
    """(x, y, heading) of a highway-env vehicle."""
    return float(vehicle.position[0]), float(vehicle.position[1]), float(vehicle.heading)


def world_to_car(points_world, pose) -> np.ndarray:
    """World points (N, 2) or (N, 3) -> car-frame points (N, 3) of a car at ``pose`` = (x, y, heading).

    The car's x axis is its heading, its y axis is to its right (world +y at heading 0).
    Points given in 2D are on the ground (z = 0).
    """
    points = np.atleast_2d(np.asarray(points_world, dtype=float))
    x, y, heading = pose
    c, s = math.cos(heading), math.sin(heading)
    dx, dy = points[:, 0] - x, points[:, 1] - y
    z = points[:, 2] if points.shape[1] > 2 else np.zeros(len(points))
    return np.stack([c * dx + s * dy, -s * dx + c * dy, z], axis=1)


def car_to_world(points_car, pose) -> np.ndarray:
    """Car-frame points (N, 2) or (N, 3) -> world points (N, 3) (z kept) for ego ``pose``."""
    points = np.atleast_2d(np.asarray(points_car, dtype=float))
    x, y, heading = pose
    c, s = math.cos(heading), math.sin(heading)
    z = points[:, 2] if points.shape[1] > 2 else np.zeros(len(points))
    return np.stack([x + c * points[:, 0] - s * points[:, 1], y + s * points[:, 0] + c * points[:, 1], z], axis=1)
