"""e2e_course: end-to-end learning of highway driving from demonstrations.

A course package after Jaladi et al., "End-To-End Training and Testing Gamification
Framework to Learn Human Highway Driving": collect (notebook 01), balance and augment (02),
train PilotNet vs transfer models (03), drive closed-loop (04), the GTA V backend (05) and
why the model steers (06). Importing the package registers the gymnasium env
``e2e_course/Highway-v0`` (the course's task; see :mod:`e2e_course.sim.env`) without importing
highway-env or torch.
"""
from ._version import __version__
from .controls import Controls, ControlsError
from .notebook import setup_notebook
from .presets import PRESETS, get_preset

# The short public face the notebooks use: each name is its stage's entry, loaded on first use so that
# ``import e2e_course`` stays light (no torch, no highway-env).
FACE = {
    "make_backend": "drive.backends", "run_episode": "drive.loop",                   # notebook 01
    "collect": "record.collect", "CollectConfig": "record.config",
    "open_dataset": "data.dataset", "preprocess": "data.preprocess",                 # notebook 02
    "train": "learn.train", "TrainConfig": "learn.train", "train_one": "learn.train_one",   # notebook 03
    "evaluate": "evaluation.metrics", "EvalConfig": "evaluation.metrics",            # notebook 04
    "run_suite": "evaluation.benchmark",
    "run_pipeline": "experiments.pipeline", "PipelineConfig": "experiments.pipeline",
    "Explainer": "explain.maps",                                                      # notebook 06
}


def __getattr__(name: str):
    if name in FACE:
        import importlib
        return getattr(importlib.import_module(f"{__name__}.{FACE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *FACE])


def _register_envs() -> None:
    import gymnasium
    if "e2e_course/Highway-v0" not in gymnasium.registry:
        gymnasium.register(id="e2e_course/Highway-v0", entry_point="e2e_course.sim.env:CourseEnv",
                           max_episode_steps=None)


_register_envs()

__all__ = ["Controls", "ControlsError", "PRESETS", "get_preset", "setup_notebook", "__version__", *FACE]
