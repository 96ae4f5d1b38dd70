"""Lazy, optional imports for the GTA V backend (notebook 05)."""
from __future__ import annotations

import importlib
import sys

from ..errors import CourseError

INSTALL = {
    "mss": "pip install mss",
    "dxcam": "pip install dxcam  (Windows only)",
    "vgamepad": "pip install vgamepad  (Windows; its installer adds the ViGEmBus driver)",
    "pyvjoystick": "install vJoy, then pip install pyvjoystick  (Windows only)",
    "pyvjoy": "install vJoy, then pip install pyvjoy  (Windows only)",
    "pygame": "pip install pygame-ce  (never plain pygame: it clobbers pygame-ce)",
}


class GTADependencyError(CourseError, ImportError):
    """A driver or library the GTA V backend needs is not installed (the message says how)."""


class CaptureError(CourseError, RuntimeError):
    """The screen could not be grabbed (window gone, region off-screen, capture library failed)."""


def require(module: str, what: str, windows_only: bool = False):
    """Import ``module`` or raise :class:`GTADependencyError` naming the package and the install step."""
    top = module.split(".")[0]
    hint = INSTALL.get(top, f"pip install {top}")
    if windows_only and sys.platform != "win32":
        raise GTADependencyError(f"{what} needs Windows ({top}); this is {sys.platform}. "
                                 f"On Windows: {hint}, or `pip install -r environment-gta.txt`")
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise GTADependencyError(f"{what} needs the package {top!r}, which is not installed ({exc}). "
                                 f"Install it: {hint}, or `pip install -r environment-gta.txt`") from None
    except OSError as exc:          # a DLL or driver behind the package is missing
        raise GTADependencyError(f"{what}: {top!r} is installed but its driver could not be loaded ({exc}). "
                                 f"Reinstall: {hint}") from None
