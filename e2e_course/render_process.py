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
One render process serves every simulator of a Python process (collect's conditions).

``collect(render_process=True)`` uses it; it is off by default because sending snapshots and
frames costs the simulator's process about as much as drawing saves (``bench/collect.py``).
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


class _View:
    """One simulator's scene in the render process: its renderer (lighting), road and vehicles."""

    def __init__(self, lighting: str, shadows: float):
        from .dashcam import DashcamRenderer, Lighting
        self.renderer = DashcamRenderer(lighting=Lighting(time_of_day=lighting, shadows=shadows))
        self.road, self.ego, self.bodies = None, _Body(), {}

    def frames(self, pose, keys, rows, shifts) -> list[bytes]:
        (x, y, heading), ego = pose, self.ego
        ego.position, ego.heading = np.array([x, y]), heading
        self.bodies = {k: self.bodies.get(k) or _Body() for k in keys}
        for key, (bx, by, bh, length, width) in zip(keys, rows.tolist()):
            body = self.bodies[key]
            body.position, body.heading, body.LENGTH, body.WIDTH = np.array([bx, by]), bh, length, width
        self.road.vehicles = [ego, *self.bodies.values()]
        return [self.renderer.render(self.road, ego, shift_m=shift).tobytes() for shift in shifts]


def _serve(conn) -> None:
    """The render process: requests of each view in, its frames (or an error) out, in order."""
    views: dict[int, _View] = {}
    try:
        while True:
            message = conn.recv()
            kind, vid = message[0], message[1] if len(message) > 1 else None
            if kind == "close":
                return
            if kind == "view":                     # a simulator's dashcam: its light
                views[vid] = _View(*message[2:])
            elif kind == "reset":                  # a new episode: colours re-seeded, its road
                views[vid].renderer.reset(message[2])
                views[vid].road, views[vid].bodies = _Road(pickle.loads(message[3])), {}
            elif kind == "road":                   # the road changed mid-episode
                views[vid].road.network = pickle.loads(message[2])
            elif kind == "drop":
                views.pop(vid, None)
            else:
                for frame in views[vid].frames(*message[2:]):
                    conn.send_bytes(frame)
    except (EOFError, OSError, KeyboardInterrupt):  # the simulator's process closed or was interrupted
        return
    except Exception:                              # noqa: BLE001 - reported to the simulator's process
        conn.send_bytes(b"ERROR" + traceback.format_exc().encode())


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

    MAX_IN_FLIGHT = 32            # requests are at most about 3 kB (60 cars): 32 fit in a socket buffer

    def __init__(self, frame_shape: tuple):
        if os.name != "posix":
            raise RenderProcessError("render_process=True needs Linux or macOS (a socket pair handed to the child); "
                                     "here collect must draw the frames in place (its default, render_process=False)")
        ours, theirs = socket.socketpair()
        self.process = subprocess.Popen(
            [sys.executable, "-m", "e2e_course.render_process", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL)
        theirs.close()
        self._socket = ours
        self.conn = Connection(os.dup(ours.fileno()))
        self.frame_shape = tuple(frame_shape)
        self.pending: collections.deque = collections.deque()
        self.views = 0

    _shared: RenderProcess | None = None

    @classmethod
    def shared(cls, frame_shape: tuple) -> RenderProcess:
        """The one render process of this Python process (started on first use), which every
        :class:`ProcessDashcamView` uses: collect's simulators of several conditions share it."""
        if cls._shared is None or cls._shared.process.poll() is not None:
            cls._shared = cls(frame_shape)
        return cls._shared

    def add_view(self, lighting: str, shadows: float) -> int:
        self.views += 1
        vid = next(_serials)
        self._send(("view", vid, lighting, shadows))
        return vid

    def drop_view(self, vid: int) -> None:
        """Forget a view; the process ends with its last view."""
        self.views -= 1
        if self.views > 0:
            self._send(("drop", vid))
            return
        self.close()
        if RenderProcess._shared is self:
            RenderProcess._shared = None

    def reset(self, vid: int, seed, network) -> None:
        self._send(("reset", vid, seed, pickle.dumps(network)))

    def set_road(self, vid: int, network) -> None:
        self._send(("road", vid, pickle.dumps(network)))

    def submit(self, vid: int, road, ego, shifts) -> list[PendingFrame]:
        """Frames of this instant from cameras shifted ``shifts`` m (0: the centre camera)."""
        while self.pending and (len(self.pending) >= self.MAX_IN_FLIGHT or self.conn.poll(0)):
            self._receive_one()
        frames = [PendingFrame(self, self.frame_shape) for _ in shifts]
        self.pending.extend(frames)
        self._send(("frame", vid, *scene_snapshot(road, ego), tuple(shifts)))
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

    def __init__(self, sim, lighting: str = "day", shadows: float = 0.0):
        from .dashcam import DashcamRenderer
        self.sim = sim
        self.frame_shape = DashcamRenderer().frame_shape
        self.process = RenderProcess.shared(self.frame_shape)
        self.vid = self.process.add_view(lighting, shadows)

    def reset(self, seed: int | None = None) -> None:
        self._network = self.sim.road.network
        self.process.reset(self.vid, seed, self._network)

    def render(self, shift_m: float = 0.0, labels: bool = False) -> PendingFrame:
        """The pending frame of this instant from the camera moved ``shift_m`` sideways."""
        if labels:
            raise ValueError("class maps are drawn in the simulator's process: use DashcamView for labels=True")
        if self.sim.road.network is not self._network:      # a new road mid-episode
            self._network = self.sim.road.network
            self.process.set_road(self.vid, self._network)
        return self.process.submit(self.vid, self.sim.road, self.sim.vehicle, (shift_m,))[0]

    def close(self) -> None:
        if self.vid is not None:
            self.process.drop_view(self.vid)
            self.vid = None


if __name__ == "__main__":          # the render process: python -m e2e_course.render_process FD
    _serve(Connection(int(sys.argv[1])))
