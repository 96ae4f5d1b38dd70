"""Stand-ins for the pad and the screen, for tests, benchmarks and the Linux demo of notebook 05.

They behave like the real objects (pygame's Joystick, :class:`ScreenCapture`) but produce
scripted values; nothing here pretends to be the game.
"""
from __future__ import annotations

import numpy as np


class ScriptedJoystick:
    """A pygame-Joystick look-alike that plays back ``frames`` of ``(axes, pressed_buttons)``.

    Each :meth:`advance` (the reader's ``pump``) moves to the next frame; the last frame
    repeats. ``axes`` is a sequence of floats; ``pressed_buttons`` a set of indices.
    """

    def __init__(self, frames, n_axes: int = 6, n_buttons: int = 11, name: str = "Scripted Xbox pad"):
        self.frames = [(tuple(a) + (-1.0,) * (n_axes - len(a)), frozenset(b)) for a, b in frames]
        self.n_axes, self.n_buttons, self._name = n_axes, n_buttons, name
        self.i = -1

    def advance(self) -> None:
        self.i = min(self.i + 1, len(self.frames) - 1)

    def _frame(self):
        return self.frames[max(self.i, 0)]

    def get_name(self) -> str:
        return self._name

    def get_numaxes(self) -> int:
        return self.n_axes

    def get_axis(self, i: int) -> float:
        return float(self._frame()[0][i])

    def get_numbuttons(self) -> int:
        return self.n_buttons

    def get_button(self, i: int) -> int:
        return int(i in self._frame()[1])


class ScriptedController:
    """A ``pygame._sdl2.controller.Controller`` look-alike that plays back ``frames`` of
    ``(axes, pressed)``: ``axes`` in SDL's GameController units (sticks -32768..32767,
    triggers 0..32767, in SDL's axis order: left X, left Y, right X, right Y, LT, RT) and
    ``pressed`` a set of SDL button numbers (A 0, B 1, X 2, Y 3, Back 4, Guide 5, Start 6, ...).
    Each :meth:`advance` moves to the next frame; the last frame repeats."""

    def __init__(self, frames, name: str = "Xbox Series X Controller"):
        self.frames = [(tuple(a) + (0,) * (6 - len(a)), frozenset(b)) for a, b in frames]
        self.name = name
        self.i = -1
        self.closed = False

    def advance(self) -> None:
        self.i = min(self.i + 1, len(self.frames) - 1)

    def get_axis(self, axis: int) -> int:
        return int(self.frames[max(self.i, 0)][0][axis])

    def get_button(self, button: int) -> bool:
        return button in self.frames[max(self.i, 0)][1]

    def quit(self) -> None:
        self.closed = True


def controller_frame(steer: float = 0.0, rt: float = 0.0, lt: float = 0.0, buttons=()):
    """One ScriptedController frame: stick X ``steer`` (-1..1), triggers ``rt``/``lt`` (0..1),
    SDL button numbers ``buttons``."""
    axes = [round(steer * 32767), 0, 0, 0, round(lt * 32767), round(rt * 32767)]
    return axes, set(buttons)


def pad_frame(steer: float = 0.0, rt: float = 0.0, lt: float = 0.0, buttons=(), layout=(0, 4, 5)):
    """One ScriptedJoystick frame for stick X ``steer`` (-1..1) and triggers pressed ``rt``/``lt``
    (0..1), in SDL's raw values (a released trigger reads -1) for the axes ``layout``."""
    axes = [0.0, 0.0, 0.0, 0.0, -1.0, -1.0]
    s, lt_axis, rt_axis = layout
    axes[s], axes[lt_axis], axes[rt_axis] = steer, 2 * lt - 1, 2 * rt - 1
    return axes, set(buttons)


class SyntheticCapture:
    """A ``grab()``-able screen that returns numbered test frames: frame k has every pixel of
    its first row equal to ``k % 256`` and a road-like gradient below, so a recording can be
    checked frame by frame. ``fail_at`` makes that grab raise (a vanished window)."""

    def __init__(self, height: int = 90, width: int = 160, fail_at: int | None = None):
        self.frame_shape = (height, width, 3)
        self.count, self.fail_at = 0, fail_at
        self.fps = 0.0
        y = np.linspace(0, 255, height, dtype=np.float32)[:, None, None]
        self._base = np.broadcast_to(y, self.frame_shape).astype(np.uint8)

    def grab(self) -> np.ndarray:
        if self.fail_at is not None and self.count >= self.fail_at:
            raise OSError("window closed")
        frame = self._base.copy()
        frame[0, :, :] = self.count % 256
        self.count += 1
        return frame

    def close(self) -> None:
        pass
