"""Reading a learner's answer and printing the verdict, shared by every exercise module.

A wrong type or a missing answer reads as None, so a check says "not yet" instead of raising.
"""
from __future__ import annotations

import math


def verdict(ok: bool, right: str, hint: str) -> bool:
    """Print "right: ..." or "not yet: <hint>" and return ``ok``."""
    print(("right: " + right) if ok else ("not yet: " + hint))
    return ok


def correct(why: str) -> bool:
    """Print "right: <why>" and return True."""
    return verdict(ok=True, right=why, hint="")


def not_yet(hint: str) -> bool:
    """Print "not yet: <hint>" and return False."""
    return verdict(ok=False, right="", hint=hint)


def number(x) -> float | None:
    """A finite float, or None."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def integer(x) -> int | None:
    """A whole number (3 or 3.0), or None."""
    v = number(x)
    return int(v) if v is not None and v == int(v) else None


def pair(x) -> tuple[float, float] | None:
    """Two finite floats, or None."""
    try:
        a, b = x
    except (TypeError, ValueError):
        return None
    a, b = number(a), number(b)
    return None if a is None or b is None else (a, b)
