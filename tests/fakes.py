"""Scripted stand-ins for the simulator, shared by the tests (no highway-env inside).

Each backend follows the backend protocol (``reset``, ``step``, ``intervene``, ``close``) and
makes frames that a test can check or a network can learn from.
"""
import numpy as np

from e2e_course.drive.backends.base import DrivingStatus, Observation
from e2e_course.controls import Controls
from e2e_course.drive.drivers.base import Driver, DriverOutput
from e2e_course.drive.loop import run_episode
from e2e_course.record.recorder import DatasetRecorder

TOPDOWN = (66, 232, 3)


class DriftBackend:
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


class PatternBackend:
    """Frames whose pixels encode (seed, step), with a red patch; enough to test the data pipeline."""

    name, frame_shape, fps = "highway", TOPDOWN, 15.0

    def reset(self, seed=None):
        self.seed, self.t = seed or 0, 0
        return self._obs()

    def _obs(self):
        frame = np.full(TOPDOWN, (self.seed * 37 + self.t) % 256, np.uint8)
        frame[10:20, 40:60] = (255, 0, 0)
        return Observation(frame, DrivingStatus(time=self.t / self.fps, speed=20.0))

    def step(self, controls):
        self.t += 1
        return self._obs()

    def intervene(self):
        return self._obs()

    def close(self):
        pass


class LearnableBackend:
    """A learnable world: a bright line's row encodes steering, a patch's brightness throttle;
    the label is in ``status.extra["label"]`` for :class:`LabelDriver`."""

    name, frame_shape, fps = "highway", TOPDOWN, 10.0

    def reset(self, seed=None):
        self.rng = np.random.default_rng(seed)
        return self._obs()

    def _obs(self):
        s, t = self.rng.uniform(-80, 80), self.rng.uniform(-50, 50)
        f = np.full(self.frame_shape, 60, np.uint8)
        r = int(round(33 + s / 100 * 25))
        f[r - 2:r + 3, 32:] = 250
        f[:10, 200:] = int(128 + t * 2)
        return Observation(f, DrivingStatus(extra={"label": (s, t)}))

    def step(self, controls):
        return self._obs()

    def intervene(self):
        return self._obs()

    def close(self):
        pass


class NoiseBackend:
    """Random frames with random steering labels (feature-cache tests)."""

    name, frame_shape, fps = "highway", TOPDOWN, 10.0

    def reset(self, seed=None):
        self.rng = np.random.default_rng(seed)
        return self._obs()

    def _obs(self):
        return Observation(self.rng.integers(0, 256, self.frame_shape, dtype=np.uint8),
                           DrivingStatus(extra={"label": (float(self.rng.uniform(-90, 90)), 10.0)}))

    def step(self, controls):
        return self._obs()

    def intervene(self):
        return self._obs()

    def close(self):
        pass


class LabelDriver(Driver):
    """Drives (and so labels) with the controls a fake backend put in ``status.extra["label"]``."""

    def act(self, obs):
        return DriverOutput(Controls(*obs.status.extra["label"]))


class WavyDriver(Driver):
    """Sinusoidal steering; the strategy (and braking) follows the episode's seed."""

    def reset(self, seed=None, backend=None):
        self.seed, self.t = seed or 0, 0

    def act(self, obs):
        self.t += 1
        strategy = ("lane_center", "recovery", "braking")[self.seed % 3]
        throttle = -30.0 if strategy == "braking" else 20.0
        return DriverOutput(Controls(80 * np.sin(self.t / 4), throttle), strategy=strategy)


def record_labelled(root, backend_cls, episodes: int, steps: int):
    """Record ``episodes`` more episodes of ``backend_cls`` driven by :class:`LabelDriver`."""
    rec = DatasetRecorder(root, backend_cls.frame_shape, "highway", backend_cls.fps)
    for e in range(rec.next_episode, rec.next_episode + episodes):
        run_episode(backend_cls(), LabelDriver(), [rec], seed=e, episode=e, max_steps=steps)
    rec.close()
    return root


def record_wavy(root, episodes=6, steps=20):
    """A dataset of :class:`PatternBackend` frames driven by :class:`WavyDriver`."""
    rec = DatasetRecorder(root, TOPDOWN, "highway", fps=15.0)
    for ep in range(episodes):
        run_episode(PatternBackend(), WavyDriver(), [rec], seed=ep, episode=ep, max_steps=steps)
    rec.close()
    return root


def wait_until_gone(pid: int, what: str = "process", tries: int = 100) -> None:
    """Wait (up to ``tries`` tenths of a second) for process ``pid`` to end; fail naming ``what``."""
    import time
    for _ in range(tries):
        try:
            if "zombie" in open(f"/proc/{pid}/status").read().lower():
                return
        except FileNotFoundError:
            return
        time.sleep(0.1)
    raise AssertionError(f"{what} {pid} still running")
