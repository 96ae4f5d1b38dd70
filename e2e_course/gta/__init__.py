"""GTA V on Windows: screen capture, Xbox-pad recording, virtual controller (notebook 05).

Everything Windows-only (dxcam, vgamepad, vJoy, the Win32 API) is imported lazily, so
``import e2e_course.gta`` works on any system; a missing driver raises
:class:`GTADependencyError` naming the package and how to install it.
"""
from .deps import CaptureError, GTADependencyError, require

__all__ = ["CaptureError", "GTADependencyError", "require"]
