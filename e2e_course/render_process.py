"""Dashcam frames drawn in a second process while the simulator steps on (notebook 01; ``bench/collect.py``).

Recording the expert does not need a frame to choose the next control, so the frame of a
step can be drawn while the simulator computes the next one. :class:`ProcessDashcamView`
does this: at each step it sends a snapshot of the scene (the ego's pose and every other
vehicle's position, heading and size; the road network once per episode) to a render
process and returns a :class:`PendingFrame` at once. A pending frame becomes the real frame
when it is used as an array (``np.asarray``, ``np.stack``), which the recorder does when it
writes the last second of driving to disk; by then the frames are drawn.

The render process runs the same :class:`~e2e_course.dashcam.DashcamRenderer` on stand-ins
for the vehicles that keep each vehicle's identity (a serial number), so a vehicle's colour
and every frame are the same as when drawn in the simulator's process (a test compares them).
"""
from __future__ import annotations

import collections
import itertools
import os
import pickle
import socket
import subprocess
import sys
import traceback
from multiprocessing.connection import Connection

import numpy as np

from .camera import pose_of
from .errors import CourseError

_serials = itertools.count()


class RenderProcessError(CourseError, RuntimeError):
    """The render process failed or stopped; the message carries its reason."""


def scene_snapshot(road, ego) -> tuple:
    """What the renderer reads of a highway-env road: the ego's pose, and a serial number and
    (x, y, heading, length, width) for every other vehicle and object, in the road's order."""
    others = [v for v in road.vehicles if v is not ego] + list(getattr(road, "objects", ()))
    keys = [v.__dict__.setdefault("_render_serial", next(_serials)) for v in others]
    rows = [(v.position[0], v.position[1], v.heading, v.LENGTH, v.WIDTH) for v in others]
    return pose_of(ego), keys, np.array(rows, float).reshape(-1, 5)


class _Body:
    """A vehicle as the renderer reads it (its identity keeps its colour between frames)."""

    def __init__(self):
        self.position, self.heading, self.LENGTH, self.WIDTH = np.zeros(2), 0.0, 0.0, 0.0


class _Road:
    def __init__(self, network):
        self.network, self.vehicles, self.objects = network, [], ()


def _serve(conn, lighting: str, shadows: float, seed: int) -> None:
    """The render process: reset and frame requests in, frames (or an error) out, in order."""
    from .dashcam import DashcamRenderer, Lighting
    renderer = DashcamRenderer(lighting=Lighting(time_of_day=lighting, shadows=shadows), seed=seed)
    road, ego, bodies = None, _Body(), {}
    try:
        while True:
            message = conn.recv()
            if message[0] == "close":
                return
            if message[0] == "reset":              # a new episode: colours re-seeded, its road
                renderer.reset(message[1])
                road, bodies = _Road(pickle.loads(message[2])), {}
                continue
            if message[0] == "road":               # the road changed mid-episode
                road.network = pickle.loads(message[1])
                continue
            (x, y, heading), keys, rows, shifts = message[1:]
            ego.position, ego.heading = np.array([x, y]), heading
            bodies = {k: bodies.get(k) or _Body() for k in keys}
            for key, (bx, by, bh, length, width) in zip(keys, rows.tolist()):
                body = bodies[key]
                body.position, body.heading, body.LENGTH, body.WIDTH = np.array([bx, by]), bh, length, width
            road.vehicles = [ego, *bodies.values()]
            for shift in shifts:
                conn.send_bytes(renderer.render(road, ego, shift_m=shift).tobytes())
    except Exception:                              # noqa: BLE001 - reported to the simulator's process
        conn.send_bytes(b"ERROR" + traceback.format_exc().encode())
    except KeyboardInterrupt:
        return


class PendingFrame:
    """A frame being drawn in the render process; ``np.asarray(pending)`` waits for it."""

    def __init__(self, source: RenderProcess, shape: tuple):
        self.source, self.shape, self._frame = source, shape, None
        self.dtype = np.dtype(np.uint8)

    def __array__(self, dtype=None, copy=None):
        if self._frame is None:
            self.source.wait_for(self)
        return self._frame if dtype is None else self._frame.astype(dtype)


class RenderProcess:
    """A render process, and the frames asked of it, received in order.

    Frames are taken off the socket at every request (a frame is drawn while the simulator
    steps, so the last one is usually ready), and a request waits for the oldest frame while
    ``MAX_IN_FLIGHT`` are outstanding, so neither side can fill the other's socket buffer. It is
    a plain ``python -m e2e_course.render_process`` child on one end of a socket pair, not a
    multiprocessing child, so a user's script is never imported again in it."""

    MAX_IN_FLIGHT = 8

    def __init__(self, frame_shape: tuple, lighting: str = "day", shadows: float = 0.0, seed: int = 0):
        ours, theirs = socket.socketpair()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "e2e_course.render_process", str(theirs.fileno()), lighting, repr(shadows),
             str(seed)], pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL)
        theirs.close()
        self._socket = ours
        self.conn = Connection(os.dup(ours.fileno()))
        self.frame_shape = tuple(frame_shape)
        self.pending: collections.deque = collections.deque()

    def reset(self, seed, network) -> None:
        self._send(("reset", seed, pickle.dumps(network)))

    def set_road(self, network) -> None:
        self._send(("road", pickle.dumps(network)))

    def submit(self, road, ego, shifts) -> list[PendingFrame]:
        """Frames of this instant from cameras shifted ``shifts`` m (0: the centre camera)."""
        while self.pending and (len(self.pending) >= self.MAX_IN_FLIGHT or self.conn.poll(0)):
            self._receive_one()
        frames = [PendingFrame(self, self.frame_shape) for _ in shifts]
        self.pending.extend(frames)
        self._send(("frame", *scene_snapshot(road, ego), tuple(shifts)))
        return frames

    def wait_for(self, frame: PendingFrame) -> None:
        while frame._frame is None:
            self._receive_one()

    def _send(self, message) -> None:
        try:
            self.conn.send(message)
        except OSError as exc:
            raise RenderProcessError(f"dashcam render process: cannot reach it ({exc}){self._exit()}") from None

    def _receive_one(self) -> None:
        try:
            data = self.conn.recv_bytes()
        except (EOFError, OSError):
            raise RenderProcessError(f"dashcam render process stopped{self._exit()}") from None
        if data.startswith(b"ERROR"):
            raise RenderProcessError("dashcam render process failed:\n" + data[5:].decode(errors="replace"))
        self.pending.popleft()._frame = np.frombuffer(data, np.uint8).reshape(self.frame_shape)

    def _exit(self) -> str:
        code = self.process.poll()
        return "" if code is None else f" (exit code {code})"

    def close(self) -> None:
        if self.process.poll() is None:
            try:
                self.conn.send(("close",))
                self.process.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.process.kill()
                self.process.wait()
        self.conn.close()
        self._socket.close()


class ProcessDashcamView:
    """The dashcam view with its frames drawn in a :class:`RenderProcess`: ``render`` returns
    :class:`PendingFrame` s. Same frames as :class:`~e2e_course.views.DashcamView`."""

    def __init__(self, sim, lighting: str = "day", shadows: float = 0.0, seed: int = 0):
        from .dashcam import DashcamRenderer
        self.sim = sim
        self.frame_shape = DashcamRenderer().frame_shape
        self.process = RenderProcess(self.frame_shape, lighting, shadows, seed)

    def reset(self, seed: int | None = None) -> None:
        self._network = self.sim.road.network
        self.process.reset(seed, self._network)

    def render(self, shift_m: float = 0.0, labels: bool = False):
        return self.render_many((shift_m,), labels)[0]

    def render_many(self, shifts, labels: bool = False) -> list[PendingFrame]:
        """Pending frames of this instant from the cameras at ``shifts``, in one request."""
        if labels:
            raise ValueError("class maps are drawn in the simulator's process: use DashcamView for labels=True")
        if self.sim.road.network is not self._network:      # a new road mid-episode
            self._network = self.sim.road.network
            self.process.set_road(self._network)
        return self.process.submit(self.sim.road, self.sim.vehicle, shifts)

    def close(self) -> None:
        self.process.close()


if __name__ == "__main__":          # the render process: python -m e2e_course.render_process FD LIGHTING SHADOWS SEED
    _serve(Connection(int(sys.argv[1])), sys.argv[2], float(sys.argv[3]), int(sys.argv[4]))
