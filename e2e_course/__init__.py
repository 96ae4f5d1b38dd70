"""e2e_course: end-to-end learning of highway driving from demonstrations.

A course package after Jaladi et al., "End-To-End Training and Testing Gamification
Framework to Learn Human Highway Driving": collect (notebook 01), balance and augment (02),
train PilotNet vs VGG-19 (03), drive closed-loop (04), and the GTA V backend (05).
"""
__version__ = "0.1.0"

from .controls import Controls, ControlsError  # noqa: E402
from .presets import PRESETS, get_preset  # noqa: E402


def setup_notebook(seed: int = 0, quiet: bool = False):
    """Seed python/numpy/torch, set matplotlib defaults, print versions; returns the preset."""
    from .notebook import setup_notebook as _setup
    return _setup(seed, quiet=quiet)


def preprocess(frame, config=None):
    """The one pre-processing function shared by training and driving (see notebook 02)."""
    from .preprocess import preprocess as _preprocess
    return _preprocess(frame, config)


__all__ = ["Controls", "ControlsError", "PRESETS", "get_preset", "setup_notebook", "preprocess", "__version__"]
