"""The classic lesson beside Fig. 8: validation loss against the number of training frames, from
scratch against transfer (notebook 03; ``python bench/learning_curve.py``).

Every point trains the model anew on ``n`` frames drawn from the training side of one fixed
episode split (then balanced the same way) and scores it on the same validation frames, so the
only thing that changes along a curve is how much data the model saw. A frozen ImageNet backbone is expected to
need fewer frames than a network that learns its filters from nothing; the curve measures it.
"""
from __future__ import annotations

from pathlib import Path

from ..data.dataset import open_dataset
from ..presets import get_preset
from .train import TrainConfig, prepare_indices, train


def subset_sizes(train_frames: int, sizes=(500, 2_000, 10_000)) -> list[int]:
    """The sizes that fit the training side, largest last (the whole side if it is smaller)."""
    fit = sorted({min(int(s), train_frames) for s in sizes if s > 0})
    return fit or [train_frames]


def learning_curve(data, out, kinds=("pilotnet", "efficientnet_lite0"), sizes=(500, 2_000, 10_000), preset=None,
                   seed: int = 0, progress: bool = False, log=None) -> dict:
    """kind -> [(training frames, best validation loss, train seconds)]; runs kept under ``out`` (resumed)."""
    p = get_preset(preset)
    ds = open_dataset(data)
    side, _, _ = prepare_indices(ds, TrainConfig.from_preset(p, seed=seed, balance=None, train_frames=10 ** 9))
    curve: dict = {k: [] for k in kinds}
    for n in subset_sizes(min(len(side), p.train_frames), sizes):
        for kind in kinds:
            run = Path(out) / f"{kind}-{n}"
            r = train(ds, kind, run, preset=p, seed=seed, train_frames=n, resume=(run / "last.pt").exists(),
                      progress=progress, log=log)
            curve[kind].append((n, float(r.best_val_loss), float(sum(h["train_seconds"] for h in r.history))))
    return curve
