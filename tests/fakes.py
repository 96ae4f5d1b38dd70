"""A tiny scripted backend for loop and recorder tests (no simulator)."""
import numpy as np

from e2e_course.backends.base import DrivingStatus, Observation
from e2e_course.controls import Controls
from e2e_course.drivers.base import Driver, DriverOutput
from e2e_course.loop import run_episode
from e2e_course.recorder import DatasetRecorder


class LineBackend:
    """A car on a line: lateral offset integrates steering; fails when |offset| > 3 m."""

    name = "highway"
    frame_shape = (6, 8, 3)
    fps = 10.0

    def __init__(self, crash_at_step=None):
        self.crash_at_step = crash_at_step
        self.interventions = 0

    def reset(self, seed=None):
        self.t, self.k, self.lat = 0.0, 0, 0.0
        return self._obs()

    def step(self, controls):
        self.k += 1
        self.t = self.k / self.fps
        self.lat += controls.steering / 100.0
        return self._obs()

    def intervene(self):
        self.interventions += 1
        self.lat = 0.0
        return self._obs()

    def _obs(self):
        frame = np.full(self.frame_shape, self.k % 256, np.uint8)
        status = DrivingStatus(time=self.t, speed=20.0, distance=20.0 * self.t, lateral_offset=self.lat,
                               heading_error=0.0, lane_index=1, collided=self.k == self.crash_at_step,
                               out_of_lane=abs(self.lat) > 3.0)
        return Observation(frame, status)

    def close(self):
        pass


class LabelDriver(Driver):
    """Drives (and so labels) with the controls a fake backend put in ``status.extra["label"]``."""

    def act(self, obs):
        return DriverOutput(Controls(*obs.status.extra["label"]))


def record_labelled(root, backend_cls, episodes: int, steps: int):
    """Record ``episodes`` more episodes of ``backend_cls`` driven by :class:`LabelDriver`."""
    rec = DatasetRecorder(root, backend_cls.frame_shape, "highway", backend_cls.fps)
    for e in range(rec.next_episode, rec.next_episode + episodes):
        run_episode(backend_cls(), LabelDriver(), [rec], seed=e, episode=e, max_steps=steps)
    rec.close()
    return root
