"""A real X11 screen without a monitor: Xvfb plus pygame windows showing known images.

Used to prove the capture path on Linux (tests/test_gta_capture_xvfb.py, bench/gta_loop.py,
notebook 05): the pixels :class:`~e2e_course.gta.capture.ScreenCapture` returns must be the
pixels a real window shows. Needs the ``xvfb`` system package.
"""
from __future__ import annotations

import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .capture import ScreenCapture

SHOW = """
import sys
import numpy as np
import pygame
img = np.load(sys.argv[1], allow_pickle=False)
pygame.display.init()
screen = pygame.display.set_mode((img.shape[1], img.shape[0]), pygame.NOFRAME)
pygame.surfarray.blit_array(screen, img.swapaxes(0, 1))
pygame.display.flip()
print("ready", flush=True)
sys.stdin.readline()
"""


def xvfb_path() -> str | None:
    return shutil.which("Xvfb")


class VirtualScreen:
    """``with VirtualScreen() as scr: scr.show(image, (x, y))``; ``scr.display`` is e.g. ``":3"``.

    Xvfb picks a free display number itself (``-displayfd``); everything is stopped on exit.
    """

    def __init__(self, width: int = 1024, height: int = 768, timeout: float = 20.0):
        exe = xvfb_path()
        if exe is None:
            raise FileNotFoundError("Xvfb is not installed (Debian/Ubuntu: apt-get install -y xvfb)")
        self.size, self.timeout = (width, height), timeout
        self._windows: list[subprocess.Popen] = []
        self._tmp = tempfile.TemporaryDirectory(prefix="e2e-xvfb-")
        r, w = os.pipe()
        self._proc = subprocess.Popen([exe, "-displayfd", str(w), "-screen", "0", f"{width}x{height}x24",
                                       "-nolisten", "tcp"], pass_fds=(w,),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(w)
        self._fd = r                 # Xvfb writes the number, then a newline: keep r open until it exits
        got = b""
        while not got.endswith(b"\n") and select.select([r], [], [], timeout)[0]:
            chunk = os.read(r, 16)
            if not chunk:
                break
            got += chunk
        if not got.strip():
            self.close()
            raise RuntimeError(f"Xvfb did not report a display number within {timeout:g} s")
        self.display = ":" + got.decode().strip()

    def show(self, image: np.ndarray, pos=(0, 0), wait: bool = True) -> None:
        """Open a borderless window at ``pos`` (x, y) showing ``image`` (H, W, 3) uint8 RGB."""
        path = Path(self._tmp.name) / f"img{len(self._windows)}.npy"
        np.save(path, np.ascontiguousarray(image, dtype=np.uint8))
        env = dict(os.environ, DISPLAY=self.display, SDL_VIDEO_WINDOW_POS="%d,%d" % tuple(pos),
                   PYGAME_HIDE_SUPPORT_PROMPT="1")
        env.pop("SDL_VIDEODRIVER", None)
        proc = subprocess.Popen([sys.executable, "-c", SHOW, str(path)], env=env, text=True,
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        self._windows.append(proc)
        ready = select.select([proc.stdout], [], [], self.timeout)[0]
        if not ready or proc.stdout.readline().strip() != "ready":
            raise RuntimeError("the pygame window did not come up under Xvfb")
        if wait:
            self._wait_shown(image, pos)

    def _wait_shown(self, image, pos, tries: int = 100) -> None:
        """The server may paint a moment after flip(): poll until the pixels are there."""
        h, w = image.shape[:2]
        with ScreenCapture(region=(pos[0], pos[1], w, h), display=self.display, backend="mss") as cap:
            for _ in range(tries):
                if np.array_equal(cap.grab(), image):
                    return
                time.sleep(0.05)

    def close(self) -> None:
        for p in self._windows:
            try:
                p.stdin.close()
                p.wait(timeout=10)
            except Exception:
                p.kill()
        self._windows = []
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self._tmp.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
