"""Driving worlds. ``make_backend("highway")`` is the embedded default; ``"gta"`` needs Windows."""
from __future__ import annotations

from ...errors import CourseError
from .base import Backend, DrivingStatus, Observation

BACKENDS = ("highway", "gta")


class BackendError(CourseError, ValueError):
    pass


def make_backend(name: str = "highway", **kwargs) -> Backend:
    """Create a backend by name (``highway`` or ``gta``)."""
    if name == "highway":
        from .highway import HighwayBackend
        return HighwayBackend(**kwargs)
    if name == "gta":
        from .gta import GTABackend
        return GTABackend(**kwargs)
    raise BackendError(f"unknown backend {name!r}; expected one of {', '.join(BACKENDS)}")


__all__ = ["Backend", "BackendError", "DrivingStatus", "Observation", "make_backend", "BACKENDS"]
