"""Screen capture of the game region (notebook 05).

:class:`ScreenCapture` grabs a screen region as an RGB uint8 array. ``mss`` is the default
and works everywhere (Windows, macOS, Linux X11, Xvfb in the tests); ``dxcam`` (Desktop
Duplication, faster) is used on Windows when installed. The region is explicit
``(left, top, width, height)`` on the screen, the client area of a window found by its
title through the Win32 API (:func:`find_window_region`), or both: a region *inside* the
window, relative to its client area (the paper grabbed a fixed strip below the sky), so
the window may move between sessions. A region that does not fit the window, or reaches
off the screen, is refused when the capture opens, with the sizes in the message.
"""
from __future__ import annotations

import collections
import sys
import time

import cv2
import numpy as np

from .deps import CaptureError, require

BACKENDS = ("auto", "mss", "dxcam")


def check_region(region) -> tuple[int, int, int, int]:
    """``(left, top, width, height)`` as ints; raises :class:`CaptureError` if it is not one."""
    try:
        left, top, width, height = (int(v) for v in region)
    except (TypeError, ValueError):
        raise CaptureError(f"region must be (left, top, width, height), got {region!r}") from None
    if width <= 0 or height <= 0:
        raise CaptureError(f"region width and height must be positive, got {width}x{height}")
    return left, top, width, height


def place_region(region, window_rect, title: str | None = None) -> tuple[int, int, int, int]:
    """The screen region to grab: ``region`` alone, the window's client area ``window_rect``
    alone, or ``region`` relative to that client area, which it must fit inside."""
    if window_rect is None:
        return check_region(region)
    wl, wt, ww, wh = check_region(window_rect)
    if region is None:
        return wl, wt, ww, wh
    left, top, width, height = check_region(region)
    if left < 0 or top < 0 or left + width > ww or top + height > wh:
        raise CaptureError(f"region {width}x{height} at ({left}, {top}) (--region, relative to the window) does not "
                           f"fit window {title!r}: its client area is {ww}x{wh}, smaller than the region needs "
                           f"({left + width}x{top + height}); set the game to at least that resolution, or give a "
                           "--region that fits")
    return wl + left, wt + top, width, height


def check_on_screen(region, screen, what: str) -> None:
    """Raise :class:`CaptureError` if ``region`` reaches outside ``screen`` (both left, top, width, height)."""
    left, top, width, height = region
    sl, st, sw, sh = screen
    if left < sl or top < st or left + width > sl + sw or top + height > st + sh:
        raise CaptureError(f"{what} left={left} top={top} width={width} height={height} reaches outside the screen "
                           f"({sw}x{sh} at ({sl}, {st})): move the game window fully onto the screen, or give a "
                           "region inside it")


def _win32():
    """user32 with DPI awareness on, so window coordinates are physical pixels (what a grab sees)."""
    if sys.platform != "win32":
        raise CaptureError(f"finding a window by title needs Windows; this is {sys.platform}: "
                           "give an explicit region=(left, top, width, height)")
    import ctypes
    user32 = ctypes.windll.user32
    try:
        user32.SetProcessDPIAware()
    except AttributeError:
        pass
    return user32


def find_window_region(title: str, user32=None) -> tuple[int, int, int, int]:
    """Client area (no title bar or borders) of the window called ``title``, in screen pixels.

    Exact title first (``FindWindowW``); otherwise the first visible window whose title
    contains ``title`` (case-insensitive). ``user32`` is injectable for tests.
    """
    import ctypes
    from ctypes import wintypes
    user32 = user32 or _win32()
    hwnd = user32.FindWindowW(None, title)
    if not hwnd:
        hwnd = _find_by_substring(user32, title)
    if not hwnd:
        raise CaptureError(f"no window titled {title!r}: start the game in windowed mode, "
                           "or give the region explicitly")
    if user32.IsIconic(hwnd):
        raise CaptureError(f"window {title!r} is minimised: restore it (the capture reads the screen)")
    rect = wintypes.RECT()
    if not user32.GetClientRect(hwnd, ctypes.byref(rect)):
        raise CaptureError(f"GetClientRect failed for window {title!r}")
    origin = wintypes.POINT(0, 0)
    if not user32.ClientToScreen(hwnd, ctypes.byref(origin)):
        raise CaptureError(f"ClientToScreen failed for window {title!r}")
    return check_region((origin.x, origin.y, rect.right - rect.left, rect.bottom - rect.top))


def _find_by_substring(user32, title: str):
    import ctypes
    from ctypes import wintypes
    want, found = title.lower(), []
    proto = ctypes.WINFUNCTYPE(wintypes.BOOL, wintypes.HWND, wintypes.LPARAM)

    def visit(hwnd, _):
        n = user32.GetWindowTextLengthW(hwnd)
        if n and user32.IsWindowVisible(hwnd):
            buf = ctypes.create_unicode_buffer(n + 1)
            user32.GetWindowTextW(hwnd, buf, n + 1)
            if want in buf.value.lower():
                found.append(hwnd)
                return False
        return True

    user32.EnumWindows(proto(visit), 0)
    return found[0] if found else None


class ScreenCapture:
    """Grab ``region`` (screen pixels), the window ``window``, or ``region`` inside ``window``
    as (H, W, 3) uint8 RGB.

    ``backend``: ``"auto"`` (dxcam on Windows if installed, else mss), ``"mss"`` or
    ``"dxcam"``. ``display`` is the X11 display for mss on Linux (e.g. ``":99"``).
    ``locate(title)`` finds a window's client area (default :func:`find_window_region`;
    injectable for tests). :attr:`region` is what is grabbed, :attr:`requested_region` what
    was asked for. :attr:`fps` is the measured grab rate over the last ``window_frames`` grabs.
    """

    def __init__(self, region=None, window: str | None = None, backend: str = "auto",
                 display: str | None = None, window_frames: int = 30, timeout: float = 1.0, locate=None):
        if backend not in BACKENDS:
            raise CaptureError(f"capture backend must be one of {BACKENDS}, got {backend!r}")
        if region is None and window is None:
            raise CaptureError("give region=(left, top, width, height), window='title', or both "
                               "(a region inside the window)")
        self.window = window
        self.requested_region = check_region(region) if region is not None else None
        self.window_rect = (locate or find_window_region)(window) if window is not None else None
        self.region = place_region(self.requested_region, self.window_rect, window)
        self.timeout = timeout
        self._times = collections.deque(maxlen=window_frames)
        self._last = None
        if backend == "auto":
            backend = "dxcam" if sys.platform == "win32" and _installed("dxcam") else "mss"
        self.backend = backend
        if backend == "dxcam":
            dxcam = require("dxcam", "dxcam screen capture", windows_only=True)
            self._cam = dxcam.create(output_color="RGB")
            if self._cam is None:
                raise CaptureError("dxcam.create() returned no camera (is another dxcam instance open?)")
        else:
            mss = require("mss", "screen capture")
            kw = {"display": display} if display is not None else {}
            try:
                self._sct = (mss.MSS if hasattr(mss, "MSS") else mss.mss)(**kw)
            except Exception as exc:   # mss raises ScreenShotError when the display cannot be opened
                raise CaptureError(f"mss cannot open the screen{' ' + display if display else ''}: {exc}") from None
        screen = self.screen_bounds()
        if screen is not None:
            try:
                check_on_screen(self.region, screen, f"window {window!r}" if window is not None and region is None
                                else "region (--region)")
            except CaptureError:
                self.close()
                raise

    def screen_bounds(self) -> tuple[int, int, int, int] | None:
        """(left, top, width, height) of the whole screen (all monitors), or None if unknown."""
        if self.backend == "mss":
            m = self._sct.monitors[0]
            return int(m["left"]), int(m["top"]), int(m["width"]), int(m["height"])
        width, height = getattr(self._cam, "width", None), getattr(self._cam, "height", None)
        return (0, 0, int(width), int(height)) if width and height else None

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return self.region[3], self.region[2], 3

    def grab(self) -> np.ndarray:
        """One frame of the region, (height, width, 3) uint8 RGB, C-contiguous."""
        left, top, width, height = self.region
        try:
            frame = self._grab_dxcam() if self.backend == "dxcam" else self._grab_mss()
        except CaptureError:
            raise
        except Exception as exc:
            raise CaptureError(f"{self.backend} could not grab region left={left} top={top} "
                               f"width={width} height={height}: {exc}") from None
        if frame.shape != self.frame_shape:
            raise CaptureError(f"{self.backend} returned {frame.shape}, expected {self.frame_shape} "
                               f"(region partly off-screen?)")
        self._times.append(time.perf_counter())
        self._last = frame
        return frame

    def _grab_mss(self) -> np.ndarray:
        left, top, width, height = self.region
        shot = self._sct.grab({"left": left, "top": top, "width": width, "height": height})
        bgra = np.frombuffer(shot.raw, np.uint8).reshape(shot.height, shot.width, 4)
        return cv2.cvtColor(bgra, cv2.COLOR_BGRA2RGB)      # much faster than a strided numpy copy

    def _grab_dxcam(self) -> np.ndarray:
        left, top, width, height = self.region
        deadline = time.perf_counter() + self.timeout
        while True:
            frame = self._cam.grab(region=(left, top, left + width, top + height))
            if frame is not None:
                return np.ascontiguousarray(frame[:, :, :3])
            # dxcam returns None when the screen has not changed since the last grab
            if self._last is not None:
                return self._last.copy()
            if time.perf_counter() > deadline:
                raise CaptureError(f"dxcam delivered no frame within {self.timeout:g} s")
            time.sleep(0.002)

    @property
    def fps(self) -> float:
        """Grabs per second over the recent window (0 before two grabs)."""
        if len(self._times) < 2:
            return 0.0
        return (len(self._times) - 1) / max(self._times[-1] - self._times[0], 1e-9)

    def close(self) -> None:
        if getattr(self, "_sct", None) is not None:
            self._sct.close()
            self._sct = None
        cam = getattr(self, "_cam", None)
        if cam is not None:
            (getattr(cam, "release", None) or getattr(cam, "stop", lambda: None))()
            self._cam = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _installed(name: str) -> bool:
    import importlib.util
    return importlib.util.find_spec(name) is not None
