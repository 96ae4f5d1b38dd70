"""Which device a model runs on (notebook 03)."""
from __future__ import annotations

import torch


def pick_device(device=None) -> torch.device:
    """``device`` if given; else (or ``"auto"``) CUDA, then Apple's ``mps``, then CPU."""
    if device not in (None, "auto"):
        return torch.device(device)
    if torch.cuda.is_available():
        return torch.device("cuda")
    if getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
        return torch.device("mps")
    return torch.device("cpu")
