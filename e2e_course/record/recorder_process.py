"""Recording in the render process: frames drawn and written while the simulator steps on (notebook 01).

``collect(render_process=True)`` records with :class:`ProcessRecorder`. The
:class:`~e2e_course.record.recorder.DatasetRecorder` itself runs in the render process
(:mod:`e2e_course.sim.render_process`), which also draws the dashcam frames. Each step the
simulator's process sends a scene snapshot (for the frame) and the frame's label and
metadata row, and goes on at once: a frame never travels back, and the writes (chunks,
fsync, manifest, compaction) happen beside the simulation. The dataset, its commit points
and its resume are the recorder's own, so they are the same as recording in place. If the
simulator's process dies, the render process sees its socket close and still writes what it
was sent; an error in the render process (a full disk) is raised in the simulator's process
a few steps later (``RenderProcess.CHECK_EVERY`` requests at most).
"""
from __future__ import annotations

import itertools
import os

import numpy as np

from ..data.dataset import DatasetError
from ..drive.loop import Observer
from ..sim.render_process import PendingFrame, RenderProcess
from .recorder import DatasetRecorder, departures, meta_row

_ids = itertools.count()
SHARD_FRAMES = 300     # chunks merged every 20 s of driving, beside the simulation: the last wait stays short


class ProcessRecorder(Observer):
    """A :class:`~e2e_course.record.recorder.DatasetRecorder` (same arguments; ``shard_frames`` defaults
    to ``SHARD_FRAMES``) that runs in the shared render process. ``manifest`` is the dataset's
    at the start, and again after :meth:`close`."""

    def __init__(self, out: str | os.PathLike, frame_shape, backend: str, fps: float, **options):
        self.process = RenderProcess.shared()
        self.process.load(__name__)
        self.frame_shape = tuple(int(x) for x in frame_shape)
        self.rid = next(_ids)
        self.process.add_user()
        try:
            self.manifest = self.process.call("open recorder", self.rid, dict(
                out=str(out), cwd=os.getcwd(), frame_shape=self.frame_shape, backend=backend, fps=fps,
                **{"shard_frames": SHARD_FRAMES, **options}))
        except BaseException:
            self.process.drop_user()
            raise
        self.episode_tags: dict = {}       # noted in each new episode's record (collect: its condition)
        self._frames = self.manifest["counts"]["frames"]
        self.next_episode = max((e["episode"] for e in self.manifest["episodes"]), default=-1) + 1
        self._episode, self._seed, self._step, self.last_step = 0, None, 0, 0
        self._open = True

    @property
    def frames_recorded(self) -> int:
        return self._frames

    def episode_start(self, summary, obs) -> None:
        if obs.frame.shape != self.frame_shape:
            raise DatasetError(f"backend frame {obs.frame.shape} does not match recorder {self.frame_shape}")
        self._episode, self._seed, self._step = int(summary.episode), summary.seed, 0
        self.next_episode = max(self.next_episode, self._episode + 1)
        self.process.send("start episode", self.rid, self._episode, self._seed, dict(self.episode_tags))

    def step(self, obs, decision, next_obs) -> None:
        t = decision.target
        row = meta_row(self._episode, self._seed, self._step, obs.status, decision.strategy, decision.controls)
        self.process.send("step", self.rid, self._frame_ref(obs.frame), (t.steering, t.throttle), row,
                          departures(next_obs.status))
        self.last_step, self._step, self._frames = self._step, self._step + 1, self._frames + 1

    def record(self, frame, label, status, strategy: str, executed, lateral_offset: float | None = None,
               step: int | None = None) -> None:
        """One more frame of this instant (a side camera's): as :meth:`DatasetRecorder.record`."""
        row = meta_row(self._episode, self._seed, self._step if step is None else step, status, strategy,
                       executed, lateral_offset)
        self.process.send("add", self.rid, self._frame_ref(frame), (label.steering, label.throttle), row)
        self._frames += 1

    def _frame_ref(self, frame):
        """A frame held in the render process goes by its number; any other is sent."""
        if isinstance(frame, PendingFrame) and frame.source is self.process:
            return frame.fid
        return np.ascontiguousarray(frame, np.uint8).tobytes()

    def episode_end(self, summary) -> None:
        if not self.process.failed:             # else the loop is ending on its error: keep that one
            self.process.send("end episode", self.rid)

    def close(self) -> None:
        """Wait until everything sent is written; the dataset's final manifest comes back."""
        if self._open:
            self._open = False
            try:
                if not self.process.failed:         # else its error was raised already, and what it wrote stays
                    self.manifest = self.process.call("close recorder", self.rid)
            finally:
                self.process.drop_user()


# -- in the render process ---------------------------------------------------------------------
def _open(server, rid, options):
    os.chdir(options.pop("cwd", "."))       # the simulator's: a relative folder means the same, and errors name it so
    rec = DatasetRecorder(**options)
    server.state[("recorder", rid)] = rec
    return rec.manifest


def _frame(server, rec, ref) -> np.ndarray:
    return server.frame(ref) if isinstance(ref, int) else np.frombuffer(ref, np.uint8).reshape(rec.frame_shape)


def _start(server, rid, episode, seed, tags):
    server.state[("recorder", rid)].start_episode(episode, seed, tags)


def _step(server, rid, ref, controls, row, outcome):
    rec = server.state[("recorder", rid)]
    rec.add(_frame(server, rec, ref), controls, row)
    rec.count_outcome(*outcome)


def _add(server, rid, ref, controls, row):
    rec = server.state[("recorder", rid)]
    rec.add(_frame(server, rec, ref), controls, row)


def _end(server, rid):
    server.state[("recorder", rid)].episode_end(None)


def _close(server, rid):
    rec = server.state.pop(("recorder", rid))
    rec.close()
    return rec.manifest


HANDLERS = {"open recorder": _open, "start episode": _start, "step": _step, "add": _add, "end episode": _end,
            "close recorder": _close}


def on_exit(server) -> None:
    """The simulator's process went away: write what it sent (as a Ctrl-C in place would)."""
    for key in [k for k in server.state if k[0] == "recorder"]:
        try:
            server.state.pop(key).close()
        except Exception:                   # noqa: BLE001 - the other recorders still get closed
            pass
