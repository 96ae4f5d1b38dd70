"""Run sizes in one place (notebook 00 explains them).

``quick`` is for CI and a first look (seconds to a few minutes), ``laptop`` is the learner
default (minutes on a CPU), ``paper`` is the paper's scale (70,000 / 15,000 frames, 20 epochs,
batch 128; hours on a CPU, a GPU recommended). Pick one with ``--preset`` or with the
``E2E_COURSE_PRESET`` environment variable.
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, replace

ENV_VAR = "E2E_COURSE_PRESET"


@dataclass(frozen=True)
class Preset:
    name: str
    collect_frames: int        # frames recorded by the expert
    episode_seconds: float     # length of one collection episode (simulated)
    train_frames: int          # paper: 70,000
    val_frames: int            # paper: 15,000
    epochs: int                # paper: 20
    batch_size: int            # paper: 128
    patience: int              # early stopping
    eval_episodes: int
    eval_seconds: float
    vehicles_count: int        # traffic around the ego

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS: dict[str, Preset] = {
    "quick": Preset("quick", collect_frames=600, episode_seconds=20, train_frames=500, val_frames=100,
                    epochs=2, batch_size=64, patience=2, eval_episodes=2, eval_seconds=10,
                    vehicles_count=12),
    "laptop": Preset("laptop", collect_frames=12_000, episode_seconds=60, train_frames=10_000,
                     val_frames=2_000, epochs=8, batch_size=128, patience=3, eval_episodes=10,
                     eval_seconds=90, vehicles_count=20),
    "paper": Preset("paper", collect_frames=85_000, episode_seconds=120, train_frames=70_000,
                    val_frames=15_000, epochs=20, batch_size=128, patience=4, eval_episodes=10,
                    eval_seconds=300, vehicles_count=20),
}
DEFAULT_PRESET = "laptop"


class PresetError(ValueError):
    pass


def get_preset(name: "str | Preset | None" = None, **overrides) -> Preset:
    """The preset called ``name`` (or ``name`` itself if it is a Preset, e.g. a shrunk copy);
    else ``$E2E_COURSE_PRESET``; else ``laptop``."""
    if isinstance(name, Preset):
        overrides = {k: v for k, v in overrides.items() if v is not None}
        return replace(name, **overrides) if overrides else name
    name = name or os.environ.get(ENV_VAR) or DEFAULT_PRESET
    if name not in PRESETS:
        raise PresetError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}"
                          + (f" (from ${ENV_VAR})" if name == os.environ.get(ENV_VAR) else ""))
    preset = PRESETS[name]
    overrides = {k: v for k, v in overrides.items() if v is not None}
    return replace(preset, **overrides) if overrides else preset
