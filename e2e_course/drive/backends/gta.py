"""GTA V as a backend: screen capture in, virtual pad out (notebook 05).

Two modes, one class:

- **recording** (``vpad=None``): a person drives the game with the real pad; the
  :class:`~e2e_course.drive.drivers.gamepad.GamepadDriver` reads that pad for the labels and
  :meth:`step` only paces the loop and grabs the next frame;
- **driving** (``vpad="auto"``, ``"vgamepad"`` or ``"vjoy"``): :meth:`step` sends the
  model's controls through a :class:`~e2e_course.gta.vpad.SafePad` (neutral + brake on any
  failure, watchdog on stalls), then grabs the next frame.

The game gives no ground truth: lateral offset, heading and lane are ``None``, speed and
distance are NaN, and ``collided`` / ``out_of_lane`` stay False. What the evaluation
counts instead are **interventions**: the supervising person presses the supervisor key
(F8, Windows) or the pad's intervene button, or simply takes the real pad (a stick or
trigger moved past ``takeover_threshold``). The person then drives, relayed through the
virtual pad, until they hand back (the same key or button again, or the pad's pause
button). The step that ends with an intervention has ``status.intervention = True``
(``extra["intervention_source"]`` says key, button or takeover); the loop counts it as a
failure for the autonomy metric. With ``supervise=False`` the backend leaves takeovers to
the driver (:class:`~e2e_course.drive.drivers.supervised.SupervisedDriver`, which records what the
person does: ``e2e-course drive --record-takeovers``) and uses ``human`` only for the start
prompt.

:meth:`capture_settings` is what a recording stores in its manifest (``settings["capture"]``:
window, region, resize, fps), so a model trained on it drives the game grabbed the same way.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cv2
import numpy as np

from ...controls import Controls
from ...errors import CourseError
from ...gta.capture import ScreenCapture
from ...gta.deps import CaptureError
from ...gta.keys import VK, KeyPoller
from ...gta.vpad import SafePad, VirtualPad, open_virtual_pad
from .base import DrivingStatus, Observation

START_MESSAGE = ("GTA V: drive onto the highway and get up to speed, then press the pad's pause button "
                 "(Start) or Enter to begin")


def check_resize(resize) -> tuple[int, int]:
    """``(width, height)`` as positive ints; :class:`CaptureError` names ``--resize`` otherwise."""
    try:
        width, height = (int(v) for v in resize)
    except (TypeError, ValueError):
        raise CaptureError(f"resize (--resize) must be (width, height), got {resize!r}") from None
    if width <= 0 or height <= 0:
        raise CaptureError(f"resize (--resize) width and height must be positive, got {width}x{height}")
    return width, height


class GTASettingError(CourseError, ValueError):
    """A GTA backend setting out of its range (the message names the setting)."""


@dataclass(frozen=True)
class GTAConfig:
    """Every setting of the game backend (see :class:`GTABackend`).

    ``region`` and ``window``: what to grab (``region`` with ``window`` is a region inside the
    window's client area); ``fps`` paces the loop (the paper ran at 5-10 FPS); ``resize=(width,
    height)`` shrinks each grab (INTER_AREA) before it is stored or seen. ``supervisor_key``:
    ``"auto"`` (F8 where a global key can be read, else none), a key name, or None.
    ``takeover_threshold``: how far (fraction of full) the person's stick or trigger must move
    to take over. The virtual pad's watchdog brakes after ``stall_seconds`` without a command
    for ``brake_seconds`` (None: until the next command), and on close for ``hold_on_close``
    seconds. ``wait_for_start``: ask the person to say go at each reset. ``display`` and
    ``capture_backend``: the screen and the capture library (``auto``, ``mss``, ``dxcam``).
    ``supervise=False`` leaves takeovers to the driver (``drive --record-takeovers``).
    """

    region: tuple | None = None
    window: str | None = None
    fps: float = 10.0
    resize: tuple | None = None
    supervisor_key: str | None = "auto"
    takeover_threshold: float = 0.3
    stall_seconds: float = 0.5
    brake_seconds: float | None = 3.0
    hold_on_close: float = 1.0
    wait_for_start: bool = True
    display: str | None = None
    capture_backend: str = "auto"
    supervise: bool = True

    def __post_init__(self):
        def positive(name, value, zero_ok=False):
            ok = isinstance(value, (int, float)) and math.isfinite(value) and (value >= 0 if zero_ok else value > 0)
            if not ok:
                raise GTASettingError(f"GTAConfig.{name}={value!r}: must be a number {'>=' if zero_ok else '>'} 0")
        positive("fps", self.fps)
        positive("stall_seconds", self.stall_seconds)
        positive("hold_on_close", self.hold_on_close, zero_ok=True)
        if self.brake_seconds is not None:
            positive("brake_seconds", self.brake_seconds, zero_ok=True)
        if not (isinstance(self.takeover_threshold, (int, float)) and 0 < self.takeover_threshold <= 1):
            raise GTASettingError(f"GTAConfig.takeover_threshold={self.takeover_threshold!r}: must be a fraction of "
                                  "full stick or trigger in (0, 1]")
        key = self.supervisor_key
        if key is not None and key != "auto" and str(key).upper() not in VK:
            raise GTASettingError(f"GTAConfig.supervisor_key={key!r}: must be 'auto', None or one of {sorted(VK)}")
        if self.resize is not None:
            try:
                object.__setattr__(self, "resize", check_resize(self.resize))
            except CaptureError as exc:
                raise GTASettingError(f"GTAConfig.{exc}") from None


@dataclass(frozen=True)
class GTAHooks:
    """What the backend calls out to, injectable for tests: how the person is asked to start
    (``prompt``), how time passes (``clock``, ``sleep``), how a window is found (``locate``) and,
    instead of the key ``GTAConfig.supervisor_key`` names, any object with ``poll()`` (``key``)."""

    prompt: object = input
    clock: object = time.perf_counter
    sleep: object = time.sleep
    locate: object = None
    key: object = None


def supervisor_key(config: GTAConfig, hooks: GTAHooks, say=print):
    """The supervisor key's poller (None: the pad's intervene button and takeovers are the signal).
    Where ``"auto"`` finds no global key, that is said once, not silently dropped."""
    if hooks.key is not None or config.supervisor_key is None:
        return hooks.key
    if config.supervisor_key != "auto":
        return KeyPoller(config.supervisor_key)
    try:
        return KeyPoller("F8")
    except OSError as exc:
        if say is not None:
            say(f"supervisor key F8 is off ({exc}); the pad's intervene button or a takeover signals an "
                "intervention")
        return None


class GTABackend:
    """The game behind a screen region and a (virtual) pad; see the module docstring.

    ``config``: a :class:`GTAConfig`. ``capture``: anything with ``grab()`` and ``frame_shape``
    (default: a :class:`ScreenCapture` of the config's ``region`` or ``window``). ``vpad``: None
    (recording), a name (``"auto"``, ``"vgamepad"``, ``"vjoy"``), a bare VirtualPad (wrapped in a
    SafePad with the config's watchdog times) or a SafePad. ``human``: a
    :class:`~e2e_course.gta.gamepad.GamepadReader` on the person's real pad (for takeovers, the
    start prompt and relaying). ``hooks``: :class:`GTAHooks`.
    """

    name = "gta"
    view = "screen"              # what the model sees: a grab of the game window
    paced = True                   # step() holds the rate itself (drivers need not sleep)

    def __init__(self, config: GTAConfig = GTAConfig(), capture=None, vpad=None, human=None,
                 hooks: GTAHooks = GTAHooks()):
        self.config = config
        self.fps, self.resize = float(config.fps), config.resize
        self.capture = capture if capture is not None else ScreenCapture(
            region=config.region, window=config.window, backend=config.capture_backend, display=config.display,
            locate=hooks.locate)
        h, w, _ = self.capture.frame_shape
        self.frame_shape = (self.resize[1], self.resize[0], 3) if self.resize else (h, w, 3)
        if vpad is None or isinstance(vpad, SafePad):
            self.pad = vpad
        else:
            raw = vpad if isinstance(vpad, VirtualPad) else open_virtual_pad(vpad)
            self.pad = SafePad(raw, stall_seconds=config.stall_seconds, brake_seconds=config.brake_seconds,
                               hold_on_close=config.hold_on_close)
        self.human, self.supervise = human, config.supervise
        self.key = supervisor_key(config, hooks) if config.supervise and self.pad is not None else None
        self.takeover_threshold = config.takeover_threshold
        self.wait_for_start, self.prompt = config.wait_for_start, hooks.prompt
        self.clock, self.sleep = hooks.clock, hooks.sleep
        self._t0 = self._next = self.clock()
        self._captured_at = None
        self.interventions = 0
        self.intervention_times: list[float] = []
        self.human_seconds = 0.0
        self.latencies_ms: list[float] = []     # capture of the frame the driver saw -> pad output

    def capture_settings(self) -> dict:
        """How the frames are grabbed, for the manifest: ``window`` (title or None), ``region``
        (as asked: screen pixels, or relative to the window), ``grabbed`` (the screen region
        grabbed), ``size`` ([width, height] grabbed), ``resize`` ([width, height] stored) and ``fps``."""
        cap = self.capture
        requested = getattr(cap, "requested_region", None)
        grabbed = getattr(cap, "region", None)
        h, w = cap.frame_shape[:2]
        return {"window": getattr(cap, "window", None), "region": list(requested) if requested else None,
                "grabbed": list(grabbed) if grabbed else None, "size": [int(w), int(h)],
                "resize": list(self.resize) if self.resize else None, "fps": self.fps}

    # -- protocol -------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> Observation:
        """No reset in a game: park the virtual pad and wait until the person says go."""
        if self.pad is not None:
            self.pad.park()
        if self.wait_for_start:
            self._wait_for_person(START_MESSAGE)
        self._t0 = self._next = self.clock()
        self.interventions, self.intervention_times, self.human_seconds = 0, [], 0.0
        self.latencies_ms = []
        return self.observe()

    def step(self, controls: Controls) -> Observation:
        if self.pad is not None:
            self.pad.send(controls)
            if self._captured_at is not None:
                self.latencies_ms.append((self.clock() - self._captured_at) * 1000.0)
        intervention, source, done = False, None, False
        if self.pad is not None and self.human is not None and self.supervise:
            source, done, state = self._check_supervisor()
            if source is not None and not done:
                intervention = True
                done = self._take_over(source, state)
        self._pace()
        obs = self.observe()
        obs.done = done
        if done and self.pad is not None:
            self.pad.safe_stop("quit")
        obs.status.extra.update(intervention_source=source)
        obs.status.intervention = intervention
        return obs

    def intervene(self) -> Observation:
        """The person takes over now and drives until they hand back; returns a fresh observation."""
        self.interventions += 1
        self.intervention_times.append(self.clock() - self._t0)
        self._take_over("request", counted=True)
        self._next = self.clock()
        return self.observe()

    def observe(self) -> Observation:
        """Grab a frame now (a capture failure brakes the virtual pad and raises CaptureError)."""
        try:
            frame = self.capture.grab()
        except Exception as exc:
            if self.pad is not None:
                self.pad.safe_stop("capture failure")
            if isinstance(exc, CaptureError):
                raise
            raise CaptureError(f"screen capture failed: {exc}") from exc
        self._captured_at = self.clock()
        if self.resize is not None and frame.shape[:2] != (self.resize[1], self.resize[0]):
            frame = cv2.resize(frame, self.resize, interpolation=cv2.INTER_AREA)
        status = DrivingStatus(time=self._captured_at - self._t0, speed=math.nan, distance=math.nan,
                               lateral_offset=None, heading_error=None, lane_index=None, lane_width=None,
                               collided=False, out_of_lane=False,
                               extra={"interventions": self.interventions, "human_seconds": self.human_seconds,
                                      "capture_fps": getattr(self.capture, "fps", None)})
        return Observation(frame=np.ascontiguousarray(frame), status=status, done=False)

    def close(self) -> None:
        if self.pad is not None:
            self.pad.close()
        close = getattr(self.capture, "close", None)
        if close is not None:
            close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if self.pad is not None and exc_type is not None:
            self.pad.safe_stop(exc_type.__name__)
        self.close()
        return False

    # -- interventions --------------------------------------------------------------------------
    def _moved(self, state) -> bool:
        s, t = state.controls.normalized()
        return abs(s) > self.takeover_threshold or abs(t) > self.takeover_threshold

    def _check_supervisor(self):
        """(source, quit, pad state): what the person did since the last step."""
        state = self.human.poll()
        if self.human.was_pressed(state, "quit"):
            return "quit", True, state
        if self.key is not None and self.key.poll():
            return "key", False, state
        if self.human.was_pressed(state, "intervene"):
            return "button", False, state
        if self._moved(state):
            return "takeover", False, state
        return None, False, state

    def _take_over(self, source: str, state=None, counted: bool = False) -> bool:
        """Relay the person's pad to the virtual pad until they hand back; True if they quit."""
        if not counted:
            self.interventions += 1
            self.intervention_times.append(self.clock() - self._t0)
        start = self.clock()
        quit_ = False
        if self.human is None or self.pad is None:
            if self.pad is not None:
                self.pad.safe_stop("intervention")
            self._wait_for_person("Intervention: drive the car back to the lane centre, then press Enter")
        else:
            print(f"intervention ({source}): you drive; hand back with the pause button"
                  + (f" or {self.key.key}" if getattr(self.key, "key", None) else ""), flush=True)
            if state is not None:
                self.pad.send(state.controls)       # the person's input from this instant on
            while True:
                state = self.human.poll()
                self.pad.send(state.controls)       # the game sees the person; the watchdog stays fed
                if self.human.was_pressed(state, "quit"):
                    quit_ = True
                    break
                if (self.human.was_pressed(state, "pause") or self.human.was_pressed(state, "intervene")
                        or (self.key is not None and self.key.poll())):
                    break
                self.sleep(1.0 / self.fps)
        self.human_seconds += self.clock() - start
        self._next = self.clock()
        return quit_

    def _wait_for_person(self, message: str) -> None:
        if self.human is not None:
            print(message, flush=True)
            while not self.human.was_pressed(self.human.poll(), "pause"):
                if self.pad is not None:
                    self.pad.park()
                self.sleep(0.05)
        elif self.prompt is not None:
            self.prompt(message + ": ")

    def _pace(self) -> None:
        period = 1.0 / self.fps
        self._next += period
        wait = self._next - self.clock()
        if wait > 0:
            self.sleep(wait)
        elif wait < -period:          # far behind (slow model): do not try to catch up
            self._next = self.clock()
