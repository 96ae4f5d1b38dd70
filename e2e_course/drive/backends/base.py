"""What every backend returns (notebook 01 for highway-env, notebook 05 for GTA V)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ...controls import Controls


@dataclass
class DrivingStatus:
    """The car's state after a step. Ground-truth fields are ``None`` where a backend
    (GTA V) cannot know them."""

    time: float = 0.0                       # simulated seconds since reset
    speed: float = 0.0                      # m/s
    distance: float = 0.0                   # m driven since reset
    lateral_offset: float | None = 0.0      # m from the reference lane's centre, + = right
    heading_error: float | None = 0.0       # rad, vehicle minus lane heading
    lane_index: int | None = 0              # the lane the car is assigned to
    lane_width: float | None = 4.0
    collided: bool = False
    out_of_lane: bool = False               # "completely out of the lane" (see HighwayBackend)
    intervention: bool = False              # a person took over (GTA V: supervisor key or pad takeover)
    failure_kind: str | None = None         # rear-end, hit from behind, side collision, left/right edge
    # expert-only helpers (highway-env): the car ahead in the reference lane and the road shape
    front_gap: float | None = None          # m bumper to bumper, None if nothing within range
    front_speed: float | None = None        # m/s
    curvature: float | None = None          # 1/m of the lane ahead, + = turning right
    extra: dict = field(default_factory=dict)


@dataclass
class Observation:
    frame: np.ndarray            # (H, W, 3) uint8 RGB, what a camera / screen grab shows
    status: DrivingStatus
    done: bool = False           # the backend cannot go on (end of road, game quit)


class Backend(Protocol):
    """A driving world: ``reset(seed)`` then ``step(controls)`` until ``done``."""

    name: str
    frame_shape: tuple[int, int, int]
    fps: float                   # steps per simulated second (policy frequency)

    def reset(self, seed: int | None = None) -> Observation: ...

    def step(self, controls: Controls) -> Observation: ...

    def intervene(self) -> Observation:
        """A safety driver's takeover after a failure: back on the lane centre (highway-env), or
        wait for the person to hand back (GTA V); returns the observation after it."""
        ...

    def close(self) -> None: ...
