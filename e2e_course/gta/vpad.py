"""Virtual controller output: the model drives the game through a virtual pad (notebook 05).

``vgamepad`` (ViGEmBus) is the default: it appears to the game as a real Xbox 360 pad,
steering on the left stick X (-32768..32767), throttle on the right trigger and brake
on the left trigger (0..255). ``vJoy`` (through ``pyvjoystick`` or ``pyvjoy``) is the
fallback: axes run 0x1..0x8000 with the centre at 0x4000 (the game then needs x360ce or
its own joystick bindings). The mapping functions below are exact and tested.

Safety is :class:`SafePad`'s job: on quit, exception, Ctrl-C, capture failure or a loop
that stalls for more than 0.5 s (a watchdog thread), the steering goes to neutral with
the brake applied; the brake is released after ``brake_seconds`` because GTA V reverses
when the brake is held at standstill.
"""
from __future__ import annotations

import atexit
import math
import threading
import time

from ..controls import FULL_BRAKE, NEUTRAL, STEERING_MAX, THROTTLE_MAX, Controls
from .deps import GTADependencyError, require

XUSB_STICK_MAX = 32767          # int16 thumb stick; -32768 is never sent, so the range is symmetric
XUSB_TRIGGER_MAX = 255          # uint8 trigger
VJOY_MIN, VJOY_CENTRE, VJOY_MAX = 0x1, 0x4000, 0x8000
HID_X, HID_Y, HID_Z, HID_RX, HID_RY, HID_RZ = 0x30, 0x31, 0x32, 0x33, 0x34, 0x35
SAFE = FULL_BRAKE               # steering 0, throttle -60: neutral with the brake applied


def _round(x: float) -> int:
    """Round half away from zero, so the mappings are symmetric about the centre."""
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def _fractions(c: Controls) -> tuple[float, float, float]:
    """(steering -1..1, throttle 0..1, brake 0..1)."""
    t = c.throttle / THROTTLE_MAX
    return c.steering / STEERING_MAX, max(t, 0.0), max(-t, 0.0)


def xusb_values(c: Controls) -> tuple[int, int, int]:
    """Controls -> Xbox 360 report (left stick X, left trigger = brake, right trigger = throttle)."""
    s, throttle, brake = _fractions(c)
    return _round(s * XUSB_STICK_MAX), _round(brake * XUSB_TRIGGER_MAX), _round(throttle * XUSB_TRIGGER_MAX)


def vjoy_axis(s: float) -> int:
    """-1..1 -> 0x1..0x8000 with 0 -> 0x4000 (each half scaled to its own length)."""
    half = (VJOY_CENTRE - VJOY_MIN) if s < 0 else (VJOY_MAX - VJOY_CENTRE)
    return VJOY_CENTRE + _round(s * half)


def vjoy_pedal(f: float) -> int:
    """0..1 -> 0x1 (released) .. 0x8000 (fully pressed)."""
    return VJOY_MIN + _round(f * (VJOY_MAX - VJOY_MIN))


def vjoy_values(c: Controls) -> tuple[int, int, int]:
    """Controls -> vJoy (steering axis, throttle axis, brake axis)."""
    s, throttle, brake = _fractions(c)
    return vjoy_axis(s), vjoy_pedal(throttle), vjoy_pedal(brake)


class VirtualPad:
    """A controller the game reads. ``send`` must be cheap; ``close`` disconnects it."""

    name = "virtual pad"

    def send(self, controls: Controls) -> None:
        raise NotImplementedError

    def close(self) -> None:
        pass


class XboxVirtualPad(VirtualPad):
    """A virtual Xbox 360 pad through vgamepad / ViGEmBus (Windows)."""

    name = "vgamepad"

    def __init__(self):
        try:
            vg = require("vgamepad", "the virtual Xbox pad", windows_only=True)
            self.pad = vg.VX360Gamepad()
        except GTADependencyError:
            raise
        except Exception as exc:   # vgamepad raises plain Exception/AssertionError when ViGEmBus is missing
            raise GTADependencyError(f"vgamepad could not connect to ViGEmBus ({exc!r}): install the ViGEmBus "
                                     "driver (pip install vgamepad runs its installer; or install ViGEmBus "
                                     "from its release page) and reboot") from None

    def send(self, controls: Controls) -> None:
        lx, lt, rt = xusb_values(controls)
        self.pad.left_joystick(x_value=lx, y_value=0)
        self.pad.left_trigger(value=lt)
        self.pad.right_trigger(value=rt)
        self.pad.update()

    def close(self) -> None:
        close = getattr(self.pad, "close", None)
        if close is not None:
            close()


class VJoyVirtualPad(VirtualPad):
    """A vJoy device (``pyvjoystick``, else ``pyvjoy``): steering on X, throttle on Z, brake on RZ."""

    name = "vjoy"

    def __init__(self, device: int = 1, steering_axis: int = HID_X, throttle_axis: int = HID_Z,
                 brake_axis: int = HID_RZ):
        try:
            lib = require("pyvjoystick.vjoy", "the vJoy virtual joystick", windows_only=True)
        except GTADependencyError as first:
            try:
                lib = require("pyvjoy", "the vJoy virtual joystick", windows_only=True)
            except GTADependencyError:
                raise first from None
        try:
            self.dev = lib.VJoyDevice(device)
        except Exception as exc:
            raise GTADependencyError(f"vJoy device {device} could not be opened ({exc!r}): install vJoy and "
                                     f"enable device {device} with axes X, Z and RZ in 'Configure vJoy'") from None
        self.axes = (steering_axis, throttle_axis, brake_axis)

    def send(self, controls: Controls) -> None:
        for axis, value in zip(self.axes, vjoy_values(controls)):
            self.dev.set_axis(axis, value)

    def close(self) -> None:
        # vJoy keeps the last values after we let go, and its reset() centres every axis
        # (half throttle and half brake): leave it with nothing pressed instead
        self.send(NEUTRAL)


class MemoryVirtualPad(VirtualPad):
    """A pad that only remembers what it was sent (tests, benchmarks, the Linux demo).

    ``sent`` holds ``(time, Controls)``; ``fail_after`` makes the n-th send raise.
    """

    name = "memory"

    def __init__(self, fail_after: int | None = None):
        self.sent: list[tuple[float, Controls]] = []
        self.fail_after, self.closed = fail_after, False

    def send(self, controls: Controls) -> None:
        if self.fail_after is not None and len(self.sent) >= self.fail_after:
            raise OSError("simulated device failure")
        self.sent.append((time.perf_counter(), controls))

    @property
    def last(self) -> Controls | None:
        return self.sent[-1][1] if self.sent else None

    def close(self) -> None:
        self.closed = True


PADS = {"vgamepad": XboxVirtualPad, "vjoy": VJoyVirtualPad, "memory": MemoryVirtualPad}


def open_virtual_pad(kind: str = "auto") -> VirtualPad:
    """``auto``: vgamepad, else vJoy; or one of ``vgamepad``, ``vjoy``, ``memory`` by name."""
    if kind == "auto":
        try:
            return XboxVirtualPad()
        except GTADependencyError as first:
            try:
                return VJoyVirtualPad()
            except GTADependencyError as second:
                raise GTADependencyError(f"no virtual controller: {first}; fallback: {second}") from None
    if kind not in PADS:
        raise GTADependencyError(f"virtual pad must be one of auto, {', '.join(PADS)}; got {kind!r}")
    return PADS[kind]()


class SafePad:
    """Wraps a :class:`VirtualPad` so that every way out leaves the car braking, not steering.

    - :meth:`safe_stop` sends neutral steering with the brake applied (:data:`SAFE`);
      after ``brake_seconds`` the watchdog releases the brake to :data:`NEUTRAL`
      (``None`` keeps braking);
    - the watchdog thread calls it when no :meth:`send` came for ``stall_seconds``;
    - ``with SafePad(...)``, :meth:`close` and interpreter exit call it too.

    ``stops`` lists the reasons (``"stall"``, ``"close"``, an exception name, ...).
    """

    def __init__(self, pad: VirtualPad, stall_seconds: float = 0.5, brake_seconds: float | None = 3.0,
                 watchdog: bool = True, clock=time.monotonic, hold_on_close: float = 0.0):
        self.pad, self.stall_seconds, self.brake_seconds = pad, stall_seconds, brake_seconds
        self.clock, self.hold_on_close = clock, hold_on_close
        self.stops: list[str] = []
        self.last_sent: Controls | None = None
        self._lock = threading.RLock()
        self._armed = False            # a send happened since the last safe stop
        self._braking_since = None     # clock time of the last safe stop still braking
        self._last_send = clock()
        self._closed = False
        self._halt = threading.Event()
        self._thread = None
        if watchdog:
            self._thread = threading.Thread(target=self._watch, name="e2e-safepad-watchdog", daemon=True)
            self._thread.start()
        atexit.register(self._at_exit)

    @property
    def name(self) -> str:
        return self.pad.name

    def send(self, controls: Controls) -> None:
        with self._lock:
            if self._closed:
                raise RuntimeError("SafePad is closed")
            try:
                self.pad.send(controls)
            except BaseException as exc:
                self.safe_stop(f"send failed: {type(exc).__name__}")
                raise
            self.last_sent = controls
            self._last_send = self.clock()
            self._armed, self._braking_since = True, None

    def park(self) -> None:
        """Neutral (no brake) and disarm the watchdog: the loop is waiting on purpose (start prompt)."""
        with self._lock:
            self.pad.send(NEUTRAL)
            self.last_sent = NEUTRAL
            self._armed, self._braking_since = False, None

    def safe_stop(self, reason: str, now: float | None = None) -> None:
        """Neutral steering, brake applied; never raises (a failing device is noted in ``stops``)."""
        with self._lock:
            self._armed = False
            try:
                self.pad.send(SAFE)
                self.last_sent = SAFE
                self._braking_since = self.clock() if now is None else now
            except Exception as exc:
                reason = f"{reason} (device failed: {exc!r})"
            self.stops.append(reason)

    def check(self, now: float | None = None) -> str | None:
        """One watchdog tick: stall -> safe stop; brake held long enough -> release. Returns the action."""
        with self._lock:
            if self._closed:
                return None
            now = self.clock() if now is None else now
            if self._armed and now - self._last_send > self.stall_seconds:
                self.safe_stop("stall", now)
                return "stall"
            if (self._braking_since is not None and self.brake_seconds is not None
                    and now - self._braking_since >= self.brake_seconds):
                self._braking_since = None
                try:
                    self.pad.send(NEUTRAL)
                    self.last_sent = NEUTRAL
                except Exception:
                    pass
                return "release"
        return None

    def _watch(self) -> None:
        period = max(0.01, self.stall_seconds / 10)
        while not self._halt.wait(period):
            self.check()

    def close(self, reason: str = "close") -> None:
        with self._lock:
            if self._closed:
                return
            self.safe_stop(reason)
        if self.hold_on_close:
            time.sleep(self.hold_on_close)
        self._halt.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        with self._lock:
            self._closed = True
            try:
                self.pad.close()
            finally:
                atexit.unregister(self._at_exit)

    def _at_exit(self) -> None:
        if not self._closed:
            self.close("exit")

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close("close" if exc_type is None else exc_type.__name__)
        return False
