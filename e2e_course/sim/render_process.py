"""Dashcam frames drawn in a second process while the simulator steps on (notebook 01; ``bench/collect.py``).

Recording the expert does not need a frame to choose the next control, so the frame of a
step can be drawn while the simulator computes the next one. :class:`ProcessDashcamView`
does this: at each step it sends a snapshot of the scene (the ego's pose and every other
vehicle's position, heading and size; the road network once per episode) to a render
process and returns a :class:`PendingFrame` at once. The frame stays in the render process:
the recorder of :mod:`e2e_course.record.recorder_process` writes it there, and anything else that
uses it as an array (``np.asarray``) fetches it.

The render process runs the same :class:`~e2e_course.sim.dashcam.DashcamRenderer` on stand-ins
for the vehicles that keep each vehicle's identity (a serial number), so a vehicle's colour
and every frame are the same as when drawn in the simulator's process (a test compares them).
One render process serves every simulator of a Python process (collect's conditions).

Nothing here reads a vehicle's or a lane's ``__dict__`` (nor pickles them): CPython would then
read every attribute of that object the slow way, and the simulator, which reads them all the
time, would step about 4 % slower (``bench/collect.py`` found it).
"""
from __future__ import annotations

import collections
import importlib
import itertools
import os
import pickle
import signal
import socket
import subprocess
import sys
import traceback
import weakref
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from ..errors import CourseError
from .camera import pose_of
from .dashcam import DashcamRenderer, Lighting
from .road import CourseRoadNetwork

_serials = itertools.count(1)
# a vehicle's serial number, kept beside it: touching a vehicle's __dict__ would make every
# attribute read of it slower in the simulator (CPython then leaves its fast attribute path)
_serial_of: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class RenderProcessError(CourseError, RuntimeError):
    """The render process failed or stopped; the message carries its reason."""


def scene_snapshot(road, ego) -> tuple:
    """What the renderer reads of a highway-env road: the ego's pose, and a serial number and
    (x, y, heading, length, width) for every other vehicle and object, in the road's order
    (float64 bytes, a row of 5 per vehicle)."""
    others = [v for v in road.vehicles if v is not ego] + list(getattr(road, "objects", ()))
    keys = [_serial_of.get(v) or _serial_of.setdefault(v, next(_serials)) for v in others]
    rows = [(v.position[0], v.position[1], v.heading, v.LENGTH, v.WIDTH) for v in others]
    return pose_of(ego), keys, np.array(rows, float).reshape(-1, 5).tobytes()     # bytes pickle 10x faster


def network_message(network) -> bytes:
    """The road network as plain data: each lane's highway-env config and the course's segment
    index. Pickling the lanes themselves would slow the simulator's every lane look-up (as
    touching a vehicle's __dict__ would, see ``_serial_of``)."""
    graph = {a: {b: [lane.to_config() for lane in lanes] for b, lanes in ends.items()}
             for a, ends in network.graph.items()}
    index = {k: getattr(network, k) for k in ("segments", "x_ranges", "stations") if hasattr(network, k)}
    return pickle.dumps((graph, index), pickle.HIGHEST_PROTOCOL)


def network_from_message(data: bytes):
    """The road network again, in the render process (same lanes, same segment index)."""
    from highway_env.road.lane import lane_from_config
    from highway_env.road.road import RoadNetwork

    graph, index = pickle.loads(data)
    network = CourseRoadNetwork() if index else RoadNetwork()
    for a, ends in graph.items():
        for b, lanes in ends.items():
            for config in lanes:
                network.add_lane(a, b, lane_from_config(config))
    for key, value in index.items():
        setattr(network, key, value)
    return network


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
        self.renderer = DashcamRenderer(lighting=Lighting(time_of_day=lighting, shadows=shadows))
        self.road, self.ego, self.bodies = None, _Body(), {}

    def frames(self, pose, keys, rows, shifts) -> list[np.ndarray]:
        (x, y, heading), ego = pose, self.ego
        ego.position, ego.heading = np.array([x, y]), heading
        self.bodies = {k: self.bodies.get(k) or _Body() for k in keys}
        for key, (bx, by, bh, length, width) in zip(keys, np.frombuffer(rows).reshape(-1, 5).tolist()):
            body = self.bodies[key]
            body.position, body.heading, body.LENGTH, body.WIDTH = np.array([bx, by]), bh, length, width
        self.road.vehicles = [ego, *self.bodies.values()]
        return [self.renderer.render(self.road, ego, shift_m=shift) for shift in shifts]


class Server:
    """The render process: its views, the frames it holds, and the handlers of each request kind.

    A request is a tuple ``(kind, *args)``; ``("call", kind, *args)`` also sends back the
    handler's result. Frames stay here until fetched or recorded: the simulator's process only
    gets one when it asks (``np.asarray`` of a pending frame). A higher layer adds handlers with
    ``("load", module)``: the module's ``HANDLERS`` dict, and its ``on_exit(server)`` at the end
    (the recorder in :mod:`e2e_course.record.recorder_process` closes its datasets there).
    """

    HOLD = 256                    # frames kept for fetching or recording (about 13 MB at 88x200)

    def __init__(self, conn):
        self.conn, self.views, self.state = conn, {}, {}
        self.held: collections.OrderedDict = collections.OrderedDict()
        self.handlers = {"view": Server.add_view, "reset": Server.reset, "road": Server.set_road,
                         "drop": Server.drop_view, "frame": Server.draw, "fetch": Server.fetch, "load": Server.load}
        self.exits: list = []

    def add_view(self, vid, lighting, shadows):        # a simulator's dashcam: its light
        self.views[vid] = _View(lighting, shadows)

    def reset(self, vid, seed, network):                # a new episode: colours re-seeded, its road
        self.views[vid].renderer.reset(seed)
        self.views[vid].road, self.views[vid].bodies = _Road(network_from_message(network)), {}

    def set_road(self, vid, network):                   # the road changed mid-episode
        self.views[vid].road.network = network_from_message(network)

    def drop_view(self, vid):
        self.views.pop(vid, None)

    def draw(self, vid, ids, pose, keys, rows, shifts):
        for fid, frame in zip(ids, self.views[vid].frames(pose, keys, rows, shifts)):
            self.held[fid] = frame
        while len(self.held) > self.HOLD:
            self.held.popitem(last=False)

    def frame(self, fid) -> np.ndarray:
        try:
            return self.held[fid]
        except KeyError:
            raise RenderProcessError(f"frame {fid} is no longer held: the render process keeps the last "
                                     f"{self.HOLD} frames") from None

    def fetch(self, fid) -> bytes:
        return self.frame(fid).tobytes()

    def load(self, module):
        mod = importlib.import_module(module)
        self.handlers.update(mod.HANDLERS)
        if hasattr(mod, "on_exit") and mod.on_exit not in self.exits:
            self.exits.append(mod.on_exit)

    def serve(self) -> None:
        """Requests in, in order, until the simulator's process closes or goes away."""
        failed = False
        try:
            self.loop()
        except Exception as exc:                    # noqa: BLE001 - reported to the simulator's process
            self.report(exc)
            failed = True
        finally:
            for on_exit in self.exits:
                on_exit(self)
        if failed:
            self.drain()

    def loop(self) -> None:
        while True:
            try:
                message = self.conn.recv()
            except (EOFError, OSError):             # the simulator's process closed or went away
                return
            if message[0] == "close":
                return
            if message[0] == "call":
                self.answer(message[1], message[2:])
            else:
                self.handlers[message[0]](self, *message[1:])

    def drain(self) -> None:
        """After an error: read on until the simulator's process hangs up. Closing with its requests
        unread would reset the socket, and the error report would be lost with them."""
        while True:
            try:
                if pickle.loads(self.conn.recv_bytes())[0] == "close":
                    return
            except (EOFError, OSError):
                return

    def answer(self, kind, args) -> None:
        """A call: its result, or its error (which is the caller's, so serving goes on)."""
        try:
            result = self.handlers[kind](self, *args)
        except Exception as exc:                    # noqa: BLE001 - raised again in the caller
            self.report(exc)
            return
        self.conn.send_bytes(b"R" + pickle.dumps(result))

    def report(self, exc: Exception) -> None:
        try:
            blob = pickle.dumps((exc, traceback.format_exc()))
        except Exception:                           # noqa: BLE001 - an exception that does not pickle
            blob = pickle.dumps((None, traceback.format_exc()))
        try:
            self.conn.send_bytes(b"E" + blob)
        except OSError:                             # nobody left to tell
            pass


class PendingFrame:
    """A frame held in the render process; ``np.asarray(pending)`` fetches it (once)."""

    def __init__(self, source: RenderProcess, shape: tuple, fid: int):
        self.source, self.shape, self.fid, self._frame = source, shape, fid, None
        self.dtype = np.dtype(np.uint8)

    def __array__(self, dtype=None, copy=None):
        if self._frame is None:
            data = self.source.call("fetch", self.fid)
            self._frame = np.frombuffer(data, np.uint8).reshape(self.shape)
        return self._frame if dtype is None else self._frame.astype(dtype)


class RenderProcess:
    """A render process (:class:`Server`) and the simulator's side of its socket.

    Requests are sent without waiting; only calls (fetching a frame, opening and closing a
    recorder) wait for their answer, so the two sides never wait on each other at once (a full
    socket only holds the simulator to the render process's pace). An error in the
    render process is the only thing it sends unasked; it is raised within ``CHECK_EVERY``
    requests (and the render process ends). It is a
    plain ``python -m e2e_course.sim.render_process`` child on one end of a socket pair, not a
    multiprocessing child, so a user's script is never imported again in it."""

    def __init__(self):
        if os.name != "posix":
            raise RenderProcessError("render_process=True needs Linux or macOS (a socket pair handed to the child); "
                                     "here collect draws and writes the frames in place (its default here)")
        ours, theirs = socket.socketpair()
        here = str(Path(__file__).resolve().parents[1])        # the child imports this very package
        path = os.pathsep.join([here, *filter(None, [os.environ.get("PYTHONPATH")])])
        self.process = subprocess.Popen(
            [sys.executable, "-m", "e2e_course.sim.render_process", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": path})
        theirs.close()
        self._socket = ours
        self.conn = Connection(os.dup(ours.fileno()))
        self.users, self.loaded, self.sent = 0, set(), 0
        self.failed = False         # it reported an error or stopped: nothing more is sent

    _shared: RenderProcess | None = None

    @classmethod
    def shared(cls) -> RenderProcess:
        """The one render process of this Python process (started on first use), which every
        :class:`ProcessDashcamView` (and recorder) uses: collect's simulators of several conditions share it."""
        if cls._shared is None or cls._shared.failed or cls._shared.process.poll() is not None:
            cls._shared = cls()
        return cls._shared

    def add_user(self) -> None:
        self.users += 1

    def drop_user(self) -> None:
        """One user less; the process ends with its last."""
        self.users -= 1
        if self.users <= 0:
            self.close()
            if RenderProcess._shared is self:
                RenderProcess._shared = None

    def add_view(self, lighting: str, shadows: float) -> int:
        self.add_user()
        vid = next(_serials)
        self.send("view", vid, lighting, shadows)
        return vid

    def drop_view(self, vid: int) -> None:
        if self.users > 1 and not self.failed:
            self.send("drop", vid)
        self.drop_user()

    def load(self, module: str) -> None:
        """Add the request handlers of ``module`` (a higher layer's) to the render process."""
        if module not in self.loaded:
            self.send("load", module)
            self.loaded.add(module)

    def reset(self, vid: int, seed, network) -> None:
        self.send("reset", vid, seed, network_message(network))

    def set_road(self, vid: int, network) -> None:
        self.send("road", vid, network_message(network))

    def submit(self, vid: int, road, ego, shifts, shape: tuple) -> list[PendingFrame]:
        """Frames of this instant from cameras shifted ``shifts`` m (0: the centre camera)."""
        frames = [PendingFrame(self, shape, next(_serials)) for _ in shifts]
        self.send("frame", vid, [f.fid for f in frames], *scene_snapshot(road, ego), tuple(shifts))
        return frames

    CHECK_EVERY = 32              # requests between looks for a reported error (a look costs as much as a send)

    def send(self, *message) -> None:
        if self.failed:
            raise RenderProcessError("dashcam render process: stopped after the error raised before")
        self.sent += 1
        if self.sent % self.CHECK_EVERY == 0 and self.conn.poll(0):     # it only speaks unasked to report an error
            self._raise(self._stop(self._receive()))
        try:
            self.conn.send_bytes(pickle.dumps(message, pickle.HIGHEST_PROTOCOL))   # a third of Connection.send's cost
        except OSError as exc:
            if self.conn.poll(0):
                self._raise(self._stop(self._receive()))
            self._stop()
            raise RenderProcessError(f"dashcam render process: cannot reach it ({exc}){self._exit()}") from None

    def call(self, kind: str, *args):
        """The result of request ``kind``, waited for; its error raised here."""
        self.send("call", kind, *args)
        data = self._receive()
        if data[:1] != b"R":
            self._raise(data)
        return pickle.loads(data[1:])

    def _receive(self) -> bytes:
        try:
            return self.conn.recv_bytes()
        except (EOFError, OSError):
            self._stop()
            raise RenderProcessError(f"dashcam render process stopped{self._exit()}") from None

    def _stop(self, report: bytes = b""):
        """It failed (its ``report`` read): close it, and let the next user start another."""
        self.failed = True
        self.close()
        if RenderProcess._shared is self:
            RenderProcess._shared = None
        return report

    @staticmethod
    def _raise(data: bytes):
        """Raise the error the render process reported: the course's own errors as they are."""
        exc, text = pickle.loads(data[1:])
        if isinstance(exc, CourseError):
            raise exc
        raise RenderProcessError("dashcam render process failed:\n" + text)

    def _exit(self) -> str:
        code = self.process.poll()
        return "" if code is None else f" (exit code {code})"

    def close(self) -> None:
        if self.process.poll() is None:
            try:
                self.conn.send(("close",))
                self.process.wait(timeout=60)       # a recorder it serves writes its last chunk first
            except (OSError, subprocess.TimeoutExpired):
                self.process.kill()
                self.process.wait()
        self.conn.close()
        self._socket.close()


class ProcessDashcamView:
    """The dashcam view with its frames drawn in a :class:`RenderProcess`: ``render`` returns
    :class:`PendingFrame` s. Same frames as :class:`~e2e_course.sim.views.DashcamView`."""

    def __init__(self, sim, lighting: str = "day", shadows: float = 0.0):
        self.sim = sim
        self.frame_shape = DashcamRenderer().frame_shape
        self.process = RenderProcess.shared()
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
        return self.process.submit(self.vid, self.sim.road, self.sim.vehicle, (shift_m,), self.frame_shape)[0]

    def close(self) -> None:
        if self.vid is not None:
            self.process.drop_view(self.vid)
            self.vid = None


if __name__ == "__main__":          # the render process: python -m e2e_course.sim.render_process FD
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # Ctrl-C goes to the simulator's process, which closes us
    Server(Connection(int(sys.argv[1]))).serve()
