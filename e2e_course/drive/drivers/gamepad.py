"""A person drives with an Xbox pad: human demonstrations with any backend (notebook 05).

With GTA V the game is the window and the person watches it; with highway-env the
driver opens a small pygame window showing the frame the network will see (rotated so
the car points up: stick right = screen right) and paces the simulation to real time.
Pause/resume and quit are pad buttons (see :class:`~e2e_course.gta.gamepad.PadMapping`);
Space and Esc do the same in the driver's window. Tag buttons (A lane_center, X recovery,
B braking by default; ``tag_buttons`` and ``tag_mode`` in the mapping) set the strategy
each frame is stored with, shown in the window caption or printed when it changes.
"""
from __future__ import annotations

import time

import numpy as np

from ...controls import NEUTRAL
from ...gta.gamepad import UNTAGGED, GamepadReader, init_pygame, next_strategy
from ..backends.base import Observation
from .base import Driver, DriverOutput


class GamepadDriver(Driver):
    """Controls come from a :class:`~e2e_course.gta.gamepad.GamepadReader`; each output is
    tagged with the current strategy (``"human"`` until a tag button sets another).

    ``show``: open a window with the frame (default: yes unless the backend is the game).
    ``rotate``: quarter turns for that window (default: 1 for highway-env, whose frames
    point the car right). ``realtime``: sleep to the backend's fps (default: unless the
    backend paces itself, as :class:`~e2e_course.drive.backends.gta.GTABackend` does).
    ``say``: where a tag change is announced when there is no window (the game has the screen).
    ``takeover_deadzone``: how far (fraction of full) a stick or trigger must move for
    :meth:`input_active`, which the supervised driver of notebook 05 reads.
    """

    name = "gamepad"
    scale = 3                    # the window shows each frame pixel as scale x scale screen pixels

    def __init__(self, reader=None, show: bool | None = None, rotate: int | None = None,
                 realtime: bool | None = None, clock=time.perf_counter, sleep=time.sleep, say=print,
                 takeover_deadzone: float = 0.3):
        if reader is None:
            reader = GamepadReader()
        self.reader = reader
        self.show, self.rotate, self.realtime = show, rotate, realtime
        self.clock, self.sleep, self.say = clock, sleep, say
        self.takeover_deadzone = takeover_deadzone
        self.strategy = UNTAGGED
        self.backend = None
        self.paused = False
        self.pauses = 0
        self._window = None
        self._next = None
        self._announced = False

    def reset(self, seed: int | None = None, backend=None) -> None:
        """New episode; the strategy tag stays as the person set it."""
        self.backend, self.paused, self._next = backend, False, None
        name = getattr(backend, "name", "")
        self._show = self.show if self.show is not None else name != "gta"
        self._rotate = self.rotate if self.rotate is not None else (1 if name == "highway" else 0)
        self._realtime = self.realtime if self.realtime is not None else not getattr(backend, "paced", False)
        if not self._show and not self._announced and self.say is not None:
            self.say(f"strategy tags: {self.reader.mapping.tag_legend()}; untagged frames are {UNTAGGED!r}")
            self._announced = True

    def act(self, obs: Observation) -> DriverOutput:
        state = self.reader.poll()
        self._tag(state)
        pause, quit_ = self._window_keys()
        if quit_ or self.reader.was_pressed(state, "quit"):
            return DriverOutput(NEUTRAL, strategy=self.strategy, stop=True)
        if pause or self.reader.was_pressed(state, "pause"):
            if self._wait_paused():
                return DriverOutput(NEUTRAL, strategy=self.strategy, stop=True)
            self._refresh(obs)
            state = self.reader.poll()
            self._tag(state)
        self._display(obs.frame, state.controls)
        self._pace()
        return DriverOutput(state.controls, strategy=self.strategy)

    def input_active(self) -> bool:
        """Is the person touching the pad: a stick or trigger past ``takeover_deadzone``?"""
        state = self.reader.last
        if state is None:
            return False
        s, t = state.controls.normalized()
        return abs(s) > self.takeover_deadzone or abs(t) > self.takeover_deadzone

    # -- strategy tags -----------------------------------------------------------------------
    def _tag(self, state) -> None:
        new = next_strategy(self.strategy, state.buttons, state.pressed, self.reader.mapping)
        if new != self.strategy:
            self.strategy = new
            if not self._show and self.say is not None:
                self.say(f"strategy: {new}")

    # -- pause -----------------------------------------------------------------------------
    def _wait_paused(self) -> bool:
        """Block until resume (True if the person quit instead). Nothing is recorded meanwhile."""
        self.paused, self.pauses = True, self.pauses + 1
        self._caption("PAUSED: press the pause button (or Space) to resume")
        try:
            while True:
                self.sleep(0.05)
                state = self.reader.poll()
                self._tag(state)
                pause, quit_ = self._window_keys()
                if quit_ or self.reader.was_pressed(state, "quit"):
                    return True
                if pause or self.reader.was_pressed(state, "pause"):
                    return False
        finally:
            self.paused, self._next = False, None

    def _refresh(self, obs: Observation) -> None:
        """After a pause in a live game the frame is stale: grab a new one in place."""
        observe = getattr(self.backend, "observe", None)
        if observe is not None:
            fresh = observe()
            obs.frame, obs.status = fresh.frame, fresh.status

    def _pace(self) -> None:
        if not self._realtime:
            return
        period = 1.0 / float(getattr(self.backend, "fps", 15.0))
        now = self.clock()
        self._next = now + period if self._next is None or self._next < now - period else self._next + period
        wait = self._next - self.clock()
        if wait > 0:
            self.sleep(wait)

    # -- window ------------------------------------------------------------------------------
    def _display(self, frame: np.ndarray, controls) -> None:
        if not self._show:
            return
        pygame = init_pygame()
        img = np.rot90(frame, self._rotate) if self._rotate else frame
        size = (img.shape[1] * self.scale, img.shape[0] * self.scale)
        if self._window is None or self._window.get_size() != size:
            self._window = pygame.display.set_mode(size)
        surf = pygame.surfarray.make_surface(np.ascontiguousarray(img.swapaxes(0, 1)))
        self._window.blit(pygame.transform.scale(surf, size), (0, 0))
        pygame.display.flip()
        self._caption(f"pad driving: steering {controls.steering:+5.0f}  throttle {controls.throttle:+4.0f}  "
                      f"[{self.strategy}]   tags: {self.reader.mapping.tag_legend()}")

    def _caption(self, text: str) -> None:
        if self._window is not None:
            import pygame
            pygame.display.set_caption(text)

    def _window_keys(self) -> tuple[bool, bool]:
        """(pause, quit) from the driver's own window (Space, Esc/close)."""
        if self._window is None:
            return False, False
        import pygame
        pause = quit_ = False
        for ev in pygame.event.get():
            if ev.type == pygame.QUIT or (ev.type == pygame.KEYDOWN and ev.key in (pygame.K_ESCAPE, pygame.K_q)):
                quit_ = True
            elif ev.type == pygame.KEYDOWN and ev.key == pygame.K_SPACE:
                pause = True
        return pause, quit_

    def close(self) -> None:
        if self._window is not None:
            import pygame
            pygame.display.quit()
            self._window = None
