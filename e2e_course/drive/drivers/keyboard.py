"""Drive highway-env yourself with the keyboard: human demonstrations without a pad (notebooks 01, 05).

Arrow keys or WASD steer, accelerate and brake; a key is on or off, so :class:`KeySmoother`
turns the held keys into the analogue stick and pedal values the paper records (a tap is
a small steer, a hold ramps). In the driver's window Space pauses and resumes, Esc (or
closing the window) quits, and 1/2/3 tag the frames "lane_center", "recovery", "braking"
(0: back to "human"), so the course's strategy mix works on your own recordings.

The keys are read from pygame's key events (KEYDOWN/KEYUP), not from the keyboard state,
so events posted with ``pygame.event.post`` drive it under any SDL video driver. Pygame
key codes follow the keyboard layout: on AZERTY use the arrows (or ZQSD, which is WASD's
place, only if you remap :data:`KEYMAP`).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Callable, Iterable, NamedTuple

import numpy as np

from ...controls import NEUTRAL, STEERING_MAX, THROTTLE_MAX, Controls
from .base import Driver, DriverOutput

LOGICAL_KEYS = ("left", "right", "throttle", "brake")
KEYMAP = {"left": "left", "a": "left", "right": "right", "d": "right",
          "up": "throttle", "w": "throttle", "down": "brake", "s": "brake"}
STRATEGY_KEYS = {"1": "lane_center", "2": "recovery", "3": "braking", "0": "human"}
PAUSE_KEY, QUIT_KEY = "space", "escape"
HELP = "arrows/WASD drive, 1/2/3/0 strategy, Space pause, Esc quit"


def _towards(value: float, target: float, step: float) -> float:
    if abs(target - value) <= step:
        return target
    return value + math.copysign(step, target - value)


@dataclass
class KeySmoother:
    """Held keys -> :class:`Controls`, with the rates of a stick and pedals (notebook 01).

    Rates are paper units per second. ``steer_rate=40``: a 1 s hold reaches 40 (0.02 rad of
    the 0.05 rad highway-env wheel), which at 25 m/s turns the car about 0.06 rad by the time
    the wheel is centred again: a lane change in about 2.5 s, the expert's pace. A tap (one
    15 Hz step) gives 40/15 = 2.7. Released, the wheel centres at ``centre_rate=120`` (a 1 s
    steer is back to 0 in 1/3 s); pressing the other side first centres it at that rate.

    Released pedals settle to ``cruise=23`` (the throttle that holds about 25 m/s on the
    highway backend, like the expert and the constant baseline) rather than 0: a key has
    no half-press, and pulsing W to hold speed would record a sawtooth throttle that no
    network can read from the frame. ``cruise=0`` gives coasting instead. Throttle ramps to
    60 at ``throttle_rate``; the brake to -60 at ``brake_rate`` (faster, as a foot on the
    brake is); both pressed: the brake wins.
    """

    steer_rate: float = 40.0
    centre_rate: float = 120.0
    throttle_rate: float = 40.0
    brake_rate: float = 160.0
    release_rate: float = 80.0
    cruise: float = 23.0

    def __post_init__(self):
        for name in ("steer_rate", "centre_rate", "throttle_rate", "brake_rate", "release_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"KeySmoother.{name} must be a positive number of units per second, got {value!r}")
        if not 0 <= self.cruise <= THROTTLE_MAX:
            raise ValueError(f"KeySmoother.cruise must lie in [0, {THROTTLE_MAX:g}], got {self.cruise!r}")
        self.reset()

    def reset(self) -> None:
        """Wheel centred, pedal at the cruise value (the episode starts at speed)."""
        self.steering, self.throttle = 0.0, float(self.cruise)

    def update(self, held: Iterable[str], dt: float) -> Controls:
        """Advance ``dt`` seconds with the logical keys ``held`` ("left", "right", "throttle", "brake")."""
        held = set(held)
        unknown = held - set(LOGICAL_KEYS)
        if unknown:
            raise ValueError(f"unknown keys {sorted(unknown)}; expected some of {LOGICAL_KEYS}")
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be a non-negative number of seconds, got {dt!r}")
        self.steering = self._steer(held, dt)
        self.throttle = self._pedal(held, dt)
        return Controls.clipped(self.steering, self.throttle)

    def _steer(self, held: set, dt: float) -> float:
        side = ("right" in held) - ("left" in held)          # both or neither: centre
        s = self.steering
        if side == 0 or s * side < 0:                          # released, or counter-steering past centre
            return _towards(s, 0.0, self.centre_rate * dt)
        return _towards(s, side * STEERING_MAX, self.steer_rate * dt)

    def _pedal(self, held: set, dt: float) -> float:
        t = self.throttle
        if "brake" in held:
            return _towards(t, -THROTTLE_MAX, self.brake_rate * dt)
        if "throttle" in held:
            # coming off the brake the pedal springs back as fast as when released
            rate = self.release_rate if t < self.cruise else self.throttle_rate
            return _towards(t, THROTTLE_MAX, rate * dt)
        return _towards(t, self.cruise, self.release_rate * dt)


class KeyEvent(NamedTuple):
    """One key event: ``kind`` "down", "up", "quit" (window closed) or "blur" (focus lost);
    ``key`` pygame's key name ("left", "w", "space", "escape", "1")."""

    kind: str
    key: str = ""


def as_event(ev) -> KeyEvent:
    """A :class:`KeyEvent` from one, or from a ``(kind, key)`` pair (for scripts and tests)."""
    if isinstance(ev, KeyEvent):
        return ev
    kind, key = (ev, "") if isinstance(ev, str) else ev
    if kind not in ("down", "up", "quit", "blur"):
        raise ValueError(f"key event kind must be 'down', 'up', 'quit' or 'blur', got {kind!r}")
    return KeyEvent(kind, str(key).lower())


class ScriptedKeys:
    """An event source for tests and demos: each call returns the next batch (then nothing)."""

    def __init__(self, batches):
        self.batches = [[as_event(e) for e in batch] for batch in batches]
        self.polls = 0

    def __call__(self) -> list[KeyEvent]:
        k, self.polls = self.polls, self.polls + 1
        return self.batches[k] if k < len(self.batches) else []


def _pygame():
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise ImportError("the keyboard driver's window needs pygame-ce: pip install pygame-ce "
                          "(highway-env installs it)") from None
    return pygame


class KeyWindow:
    """The driver's pygame window: it shows the frame and its key events are the input."""

    def __init__(self, scale: int = 3, rotate: int = 0):
        self.scale, self.rotate = scale, rotate
        self.surface = None

    def open(self, frame_shape=None) -> None:
        pygame = _pygame()
        if not pygame.display.get_init():
            pygame.display.init()
        if frame_shape is not None:
            self._set_size(self._size(frame_shape))
        pygame.display.set_caption(f"keyboard driving: {HELP}")

    def _size(self, shape) -> tuple[int, int]:
        h, w = shape[:2]
        if self.rotate % 2:
            h, w = w, h
        return w * self.scale, h * self.scale

    def _set_size(self, size) -> None:
        pygame = _pygame()
        current = pygame.display.get_surface() if pygame.display.get_init() else None
        # someone else (pygame.quit in another library) may have closed it: then open anew
        self.surface = current if current is not None and current.get_size() == size else pygame.display.set_mode(size)

    def poll(self) -> list[KeyEvent]:
        pygame = _pygame()
        if not pygame.display.get_init():
            return []
        out = []
        for ev in pygame.event.get():
            if ev.type == pygame.QUIT:
                out.append(KeyEvent("quit"))
            elif ev.type == getattr(pygame, "WINDOWFOCUSLOST", None):
                out.append(KeyEvent("blur"))
            elif ev.type in (pygame.KEYDOWN, pygame.KEYUP):
                out.append(KeyEvent("down" if ev.type == pygame.KEYDOWN else "up", pygame.key.name(ev.key)))
        return out

    def show(self, frame: np.ndarray, caption: str) -> None:
        pygame = _pygame()
        img = np.rot90(frame, self.rotate) if self.rotate else frame
        self._set_size(self._size(frame.shape))
        surf = pygame.surfarray.make_surface(np.ascontiguousarray(img.swapaxes(0, 1)))
        self.surface.blit(pygame.transform.scale(surf, self.surface.get_size()), (0, 0))
        pygame.display.flip()
        self.caption(caption)

    def caption(self, text: str) -> None:
        if self.surface is not None:
            _pygame().display.set_caption(text)

    def close(self) -> None:
        if self.surface is not None:
            _pygame().display.quit()
        self.surface = None


class KeyboardDriver(Driver):
    """A person drives with the keyboard; each output is tagged with the current strategy.

    ``events``: where key events come from, a callable returning :class:`KeyEvent` s (or
    ``(kind, key)`` pairs) each time it is polled, or a list of such batches (one per poll);
    ``None`` opens the pygame window (``scale``, ``rotate``: default 1 quarter turn for
    highway-env, whose frames point the car right) and reads its keys. ``realtime``: sleep
    to the backend's fps (default: unless the backend paces itself, ``backend.paced``).
    A key pressed and released between two steps still counts as held for one step (a tap).
    """

    name = "keyboard"

    def __init__(self, events: Callable | list | None = None, smoother: KeySmoother | None = None,
                 strategy: str = "human", scale: int = 3, rotate: int | None = None,
                 realtime: bool | None = None, clock=time.perf_counter, sleep=time.sleep):
        if strategy not in STRATEGY_KEYS.values():
            raise ValueError(f"strategy must be one of {sorted(STRATEGY_KEYS.values())}, got {strategy!r}")
        self.events = ScriptedKeys(events) if isinstance(events, (list, tuple)) else events
        self.window = KeyWindow(scale) if self.events is None else None
        self.smoother = smoother or KeySmoother()
        self.strategy = strategy
        self.rotate, self.realtime, self.clock, self.sleep = rotate, realtime, clock, sleep
        self.held: set[str] = set()
        self.tapped: set[str] = set()
        self.touched = False
        self.backend = None
        self.paused, self.pauses = False, 0
        self.dt = 1.0 / 15.0
        self._realtime = bool(realtime)
        self._next = None

    def reset(self, seed: int | None = None, backend=None) -> None:
        """New episode: wheel centred, keys released; the strategy tag stays as the person set it."""
        self.backend, self.paused, self._next = backend, False, None
        self.smoother.reset()
        self.held.clear()
        self.tapped.clear()
        self.touched = False
        self.dt = 1.0 / float(getattr(backend, "fps", 15.0))
        self._realtime = self.realtime if self.realtime is not None else not getattr(backend, "paced", False)
        if self.window is not None:
            rotate = self.rotate if self.rotate is not None else (1 if getattr(backend, "name", "") == "highway" else 0)
            self.window.rotate = rotate
            self.window.open(getattr(backend, "frame_shape", None))

    def act(self, obs) -> DriverOutput:
        pause, quit_ = self._read()
        if not quit_ and pause:
            quit_ = self._wait_paused()
        if quit_:
            return DriverOutput(NEUTRAL, strategy=self.strategy, stop=True)
        self.touched = bool(self.held | self.tapped)
        controls = self.smoother.update(self.held | self.tapped, self.dt)
        self.tapped.clear()
        if self.window is not None:
            self.window.show(obs.frame, self._caption(controls))
        self._pace()
        return DriverOutput(controls, strategy=self.strategy)

    def input_active(self) -> bool:
        """Did the person hold or tap a driving key in the last step (a takeover, notebook 05)?"""
        return self.touched

    # -- keys --------------------------------------------------------------------------------
    def _poll(self) -> list[KeyEvent]:
        source = self.window.poll if self.window is not None else self.events
        return [as_event(e) for e in source()]

    def _read(self) -> tuple[bool, bool]:
        """Apply the pending events to the held keys and the strategy; return (pause, quit)."""
        pause = quit_ = False
        for ev in self._poll():
            logical = KEYMAP.get(ev.key)
            if ev.kind == "quit" or (ev.kind == "down" and ev.key == QUIT_KEY):
                quit_ = True
            elif ev.kind == "blur":            # KEYUPs are lost while another window has focus
                self.held.clear()
            elif ev.kind == "down" and ev.key == PAUSE_KEY:
                pause = not pause
            elif ev.kind == "down" and ev.key in STRATEGY_KEYS:
                self.strategy = STRATEGY_KEYS[ev.key]
            elif ev.kind == "down" and logical:
                self.held.add(logical)
                self.tapped.add(logical)
            elif ev.kind == "up" and logical:
                self.held.discard(logical)
        return pause, quit_

    # -- pause and pacing --------------------------------------------------------------------------
    def _wait_paused(self) -> bool:
        """Block until Space again (True if the person quit instead). Nothing is recorded meanwhile."""
        self.paused, self.pauses = True, self.pauses + 1
        if self.window is not None:
            self.window.caption(f"PAUSED [{self.strategy}]: Space resumes, Esc quits, 1/2/3/0 set the strategy")
        try:
            while True:
                self.sleep(0.05)
                pause, quit_ = self._read()
                if quit_ or pause:
                    return quit_
        finally:
            self.tapped.clear()          # keys tapped while paused do not steer the next frame
            self.paused, self._next = False, None

    def _pace(self) -> None:
        if not self._realtime:
            return
        now = self.clock()
        period = self.dt
        self._next = now + period if self._next is None or self._next < now - period else self._next + period
        wait = self._next - self.clock()
        if wait > 0:
            self.sleep(wait)

    def _caption(self, controls: Controls) -> str:
        return (f"keyboard: steering {controls.steering:+5.0f}  throttle {controls.throttle:+4.0f}  "
                f"[{self.strategy}]   {HELP}")

    def close(self) -> None:
        if self.window is not None:
            self.window.close()
