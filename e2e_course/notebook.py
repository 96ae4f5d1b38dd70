"""Notebook set-up in one call (every notebook's first cell)."""
from __future__ import annotations

import os
import platform
import random

import numpy as np

from .presets import get_preset


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    try:
        import torch
        torch.manual_seed(seed)
    except ImportError:
        pass


def setup_notebook(seed: int = 0, quiet: bool = False):
    """Seed everything, set plot defaults, print device and versions; returns the active preset."""
    seed_everything(seed)
    import matplotlib
    if not _in_notebook() and "MPLBACKEND" not in os.environ and not os.environ.get("DISPLAY"):
        matplotlib.use("Agg")        # a script on a headless machine: figures go to files
    import matplotlib.pyplot as plt
    plt.rcParams.update({"figure.figsize": (9, 3.5), "figure.dpi": 80, "axes.grid": True,
                         "grid.alpha": 0.3, "axes.spines.top": False, "axes.spines.right": False})
    preset = get_preset()
    if not quiet:
        import torch

        from ._version import __version__
        device = "cuda (" + torch.cuda.get_device_name(0) + ")" if torch.cuda.is_available() else "cpu"
        print(f"e2e_course {__version__} | python {platform.python_version()} | torch {torch.__version__} "
              f"| device {device}")
        print(f"preset: {preset.name} (set E2E_COURSE_PRESET=quick|laptop|paper) | seed {seed}")
    return preset


def _in_notebook() -> bool:
    try:
        from IPython import get_ipython
        return get_ipython() is not None
    except ImportError:
        return False
