"""What every notebook does first, and the one run folder the notebooks share (notebook 00).

``setup_notebook(seed)`` seeds Python, NumPy and torch, sets plot defaults and prints the preset.
The notebooks 01-06 and ``e2e-course pipeline`` read and write one folder per preset,
``runs/<preset>/`` at the top of the course: 01's recording is what 02 balances and 03 trains on,
04 and 06 use 03's checkpoints. Each notebook can still start alone: :func:`ensure_data` and
:func:`ensure_model` record or train what is missing and reuse what is there.
"""
from __future__ import annotations

import os
import platform
import random
from pathlib import Path

import numpy as np

from .files import course_root, shown  # noqa: F401  (notebooks import shown from here)
from .plotting import in_notebook
from .presets import claim_run_folder, get_preset


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    try:
        import torch
        torch.manual_seed(seed)
    except ImportError:
        pass


def setup_notebook(seed: int = 0, quiet: bool = False):
    """Seed everything, set plot defaults, print versions and the preset; returns the active preset."""
    seed_everything(seed)
    import matplotlib
    if not in_notebook() and "MPLBACKEND" not in os.environ and not os.environ.get("DISPLAY"):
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
        print(f"preset: {preset.name} (set E2E_COURSE_PRESET=quick|laptop|paper) | seed {seed} | "
              f"run folder: runs/{preset.name}/")
    return preset


def run_folder(preset=None) -> Path:
    """``runs/<preset>/`` at the top of the course, created if missing; one holding another preset's
    run is refused with a one-line :class:`~e2e_course.presets.PresetError`."""
    p = get_preset(preset)
    return claim_run_folder(course_root() / "runs" / p.name, p)


def ensure_data(preset=None, seed: int = 0, progress: bool = True) -> Path:
    """The run folder's expert dataset (``runs/<preset>/data``), recorded if missing (resumes a partial one)."""
    from .record.collect import collect
    from .record.config import CollectConfig
    p = get_preset(preset)
    data = run_folder(p) / "data"
    collect(data, CollectConfig.from_preset(p, seed=seed, progress=progress))
    return data


def ensure_model(kind: str, preset=None, seed: int = 0, allow_random_init: bool = False,
                 progress: bool = True) -> Path:
    """``runs/<preset>/<kind>/best.pt``, trained on :func:`ensure_data` if missing (resumes a partial run)."""
    from .learn.train import TrainConfig
    from .learn.train_one import train_one
    p = get_preset(preset)
    data = ensure_data(p, seed, progress)
    config = TrainConfig.from_preset(p, model=kind, seed=seed, allow_random_init=allow_random_init)
    done = train_one(data, run_folder(p) / kind, config, progress=progress, log=lambda m: None)
    return Path(done["checkpoint"])

