"""What the camera shows: the frames the course records and its models see (notebook 01).

A view turns the simulator's state into an RGB frame:

* ``dashcam`` (the default): the driver's-eye view the paper's car had, a perspective camera
  1.4 m above the road (:mod:`e2e_course.sim.camera`, :mod:`e2e_course.sim.dashcam`), 200x88 with sky,
  horizon and cars ahead drawn as boxes; the scenario's ``lighting`` and ``shadows`` set its light;
* ``heading``: highway-env's top-down map, 3 px per metre, rotated so the car points right;
* ``world``: the same map in the world's axes. A measurement in the course's early runs found
  that with it the car's heading is invisible and a cloned policy oscillates out of its lane
  under disturbance, which is why ``heading`` rotates it.
"""
from __future__ import annotations

import cv2
import numpy as np

from ..errors import CourseError
from .dashcam import DashcamRenderer, Lighting

VIEWS = ("dashcam", "heading", "world")
TOPDOWN_SHAPE = (66, 232, 3)
PX_PER_M = 3.0
EGO_PIXEL = (65, 33)                 # (x, y) of the ego centre in a top-down frame
RENDER_SCALE = 2                     # render at 6 px/m, then INTER_AREA down to 3 px/m
GREY = (100, 100, 100)               # highway-env's background, used outside its render


class ViewError(CourseError, ValueError):
    """An unknown view, or camera settings that cannot work."""


def check_view(view: str) -> str:
    if view not in VIEWS:
        raise ViewError(f"view must be one of {', '.join(VIEWS)}, got {view!r}")
    return view


class TopDownView:
    """highway-env's top-down render cropped around the ego: (66, 232, 3) uint8 RGB."""

    frame_shape = TOPDOWN_SHAPE

    def __init__(self, sim, view: str = "heading"):
        self.sim, self.view = sim, check_view(view)
        h, w, _ = TOPDOWN_SHAPE
        s = RENDER_SCALE
        self._behind, self._half = EGO_PIXEL[0] * s, (h // 2) * s
        if view == "heading":    # room for the crop rotated by up to +-35 deg around the ego
            size, centre = (480, 460), [150 / 480, 0.5]
        else:
            size, centre = (w * s, h * s), [self._behind / (w * s), 0.5]
        sim.config.update(screen_width=size[0], screen_height=size[1], centering_position=centre,
                          scaling=PX_PER_M * s)
        self._render_ego = np.array([centre[0] * size[0], centre[1] * size[1]])

    def reset(self, seed: int | None = None) -> None:
        pass

    def render(self) -> np.ndarray:
        img = self.sim.render()
        h, w, _ = TOPDOWN_SHAPE
        if self.view == "heading":
            img = self._rotate_about_ego(img, self.sim.vehicle.heading)
        return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)

    def _rotate_about_ego(self, img: np.ndarray, theta: float) -> np.ndarray:
        h, w, _ = TOPDOWN_SHAPE
        c, s = np.cos(theta), np.sin(theta)
        ex, ey = self._render_ego
        b, half = self._behind, self._half
        # output (u, v) -> source: ego + R(theta) @ (u - behind, v - half)
        m = np.array([[c, -s, ex - c * b + s * half], [s, c, ey - s * b - c * half]], dtype=np.float64)
        if not img.flags.c_contiguous and img.transpose(1, 0, 2).flags.c_contiguous:
            img, m = img.transpose(1, 0, 2), m[::-1]   # pygame's array is transposed: warp it as stored (7x faster)
        return cv2.warpAffine(img, np.ascontiguousarray(m), (w * RENDER_SCALE, h * RENDER_SCALE),
                              flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
                              borderValue=GREY)


class DashcamView:
    """The driver's-eye camera (:class:`~e2e_course.sim.dashcam.DashcamRenderer`) on the simulator's ego."""

    def __init__(self, sim, lighting: str = "day", shadows: float = 0.0, seed: int = 0):
        self.sim = sim
        self.renderer = DashcamRenderer(lighting=Lighting(time_of_day=lighting, shadows=shadows), seed=seed)
        self.frame_shape = self.renderer.frame_shape

    def reset(self, seed: int | None = None) -> None:
        self.renderer.reset(seed)

    def render(self, shift_m: float = 0.0, labels: bool = False):
        """The frame (and with ``labels`` the class map) from the camera, moved ``shift_m`` sideways."""
        return self.renderer.render(self.sim.road, self.sim.vehicle, labels=labels, shift_m=shift_m)


def make_view(view: str, sim, scenario: dict | None = None):
    """The view object for ``view`` on simulator ``sim`` (a highway-env env); the scenario's
    ``lighting`` and ``shadows`` light the dashcam."""
    scenario = scenario or {}
    if check_view(view) == "dashcam":
        return DashcamView(sim, scenario.get("lighting", "day"), scenario.get("shadows", 0.0))
    return TopDownView(sim, view)
