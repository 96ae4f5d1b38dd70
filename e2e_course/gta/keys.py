"""A supervisor key that works while the game window has focus (Windows, notebook 05).

``GetAsyncKeyState`` reads the keyboard globally, so the person supervising the model can
press e.g. F8 without switching windows. Other systems have no such call here: the pad's
intervene button or a takeover is the signal there.
"""
from __future__ import annotations

import sys

from ..errors import CourseError

VK = {**{f"F{i}": 0x6F + i for i in range(1, 13)}, "SPACE": 0x20, "PAUSE": 0x13, "SCROLL": 0x91,
      "INSERT": 0x2D, "HOME": 0x24, "END": 0x23}


class SupervisorKeyError(CourseError, ValueError):
    """A supervisor key this module cannot read (the message lists the ones it can)."""


class KeyPoller:
    """``poll()`` is True once per press of ``key`` (edge-triggered). ``is_down`` is injectable."""

    def __init__(self, key: str = "F8", is_down=None):
        name = key.upper()
        if name not in VK:
            raise SupervisorKeyError(f"supervisor key {key!r}: must be one of {sorted(VK)}")
        self.key = name
        if is_down is None:
            if sys.platform != "win32":
                raise OSError(f"a global supervisor key needs Windows (this is {sys.platform}); "
                              "use the pad's intervene button instead")
            import ctypes
            user32, vk = ctypes.windll.user32, VK[name]
            is_down = lambda: bool(user32.GetAsyncKeyState(vk) & 0x8000)  # noqa: E731
        self.is_down = is_down
        self._was = False

    def poll(self) -> bool:
        down = bool(self.is_down())
        pressed = down and not self._was
        self._was = down
        return pressed
