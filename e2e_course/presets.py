"""Every default of a run, in one place (notebook 00 explains them).

The paper's constants (the inference rule and the collection mix) are module constants;
the run sizes are three presets: ``quick`` for CI and a first look (a few minutes; its models
drive the course and its curves),
``laptop`` the learner default (tens of minutes on a CPU), ``paper`` the paper's scale
(70,000 / 15,000 frames, 20 epochs, batch 128; a GPU recommended). Pick a preset with
``--preset`` or the ``E2E_COURSE_PRESET`` environment variable. Changing the paper's gain
is a one-line change here; every command, the pipeline and ``bench/`` read it.
"""
from __future__ import annotations

import json
import os
import platform
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from .errors import CourseError
from .files import atomic_write_json, shown

# -- the paper's constants -------------------------------------------------------------------
STEERING_GAIN = 1.5            # the model's steering is multiplied by this when it drives
THROTTLE_CAP = 0.6             # ... and its throttle capped at this fraction of full (36 of 60)
DEFAULT_MIX = {"lane_center": 45.0, "recovery": 20.0, "braking": 35.0}   # percent of frames
INTERVENTION_COST_S = 6.0      # NVIDIA's autonomy metric: each intervention costs 6 s
CONSTANT_THROTTLE = 23.0       # the constant baseline's throttle: holds about 25 m/s
DEFAULT_VIEW = "dashcam"       # the camera of new datasets (see e2e_course.sim.views)
LOCKSTEP_MAX_BATCH = 8         # at most this many episodes driven side by side by one worker
LOCKSTEP_MIN_GAIN = 0.10       # a bigger batch must cut the decision time per frame by this fraction
# driven through ONNX Runtime on a CPU: the same outputs, a faster forward (bench/onnx_runtime.py)
ONNX_RUNTIME_MODELS = ("pilotnet", "efficientnet_lite0")

# The road and traffic the expert records in, by name: collection cycles a preset's conditions per
# episode. Their settings (and the benchmark's levels) are in e2e_course.sim.scenarios.
COURSE_ONLY = ("course",)
COURSE_AND_CURVES = ("course", "tight curves")   # the quick suite's two levels, both demonstrated
EVERY_CONDITION = ("course", "dense traffic", "tight curves")

ENV_VAR = "E2E_COURSE_PRESET"
DEFAULT_PRESET = "laptop"


@dataclass(frozen=True)
class Fig9Scope:
    """What Fig. 9's rounds cover at a preset (notebook 04 runs, or finds, exactly this)."""
    rounds: int = 3
    levels: str = "cruise,traffic,curves"
    models: tuple = ("pilotnet", "efficientnet_lite0")
    ways: tuple = ("mix", "dagger")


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
    eval_episodes: int         # held-out episodes per driver (and per benchmark level)
    eval_seconds: float        # simulated seconds per evaluation episode
    vehicles_count: int        # traffic around the ego
    side_cameras_m: float | None = None   # NVIDIA's side cameras this far left and right (frames count
                                          # towards collect_frames); None, every preset: the centre camera
                                          # only, as the paper had (bench/side_cameras.py: no gain overall)
    collect_conditions: tuple = COURSE_ONLY   # scenario names cycled per collection episode (notebook 01)
    suite: str = "standard"    # the benchmark levels (a suite of e2e_course.sim.scenarios.SUITES)
    first_run_frames: int | None = None   # Fig. 9's round 0 (--iterations): a first recording of this many
                                          # frames, the course only, the default mix, trained in the iterations
                                          # folder; None: round 0 is the pipeline's own run (notebook 04)
    fig9: Fig9Scope = Fig9Scope()         # the rounds, levels and models notebook 04 shows

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def cameras(self) -> int:
        """Frames recorded per expert step: 1, or 3 with side cameras."""
        return 3 if self.side_cameras_m else 1

    @property
    def round_frames(self) -> int:
        """Frames each later round of Fig. 9 adds (the expert's in a mix round, each model's in a
        DAgger round): half of round 0's recording."""
        return (self.first_run_frames or self.collect_frames) // 2

    @property
    def collect_steps(self) -> int:
        """Simulator steps of the expert's recording (``collect_frames`` over the cameras)."""
        return self.collect_frames // self.cameras


PRESETS: dict[str, Preset] = {
    "quick": Preset("quick", collect_frames=3_000, episode_seconds=30, train_frames=2_500, val_frames=500,
                    epochs=5, batch_size=64, patience=3, eval_episodes=6, eval_seconds=30,
                    vehicles_count=12, collect_conditions=COURSE_AND_CURVES, suite="quick",
                    fig9=Fig9Scope(rounds=1, levels="cruise", models=("pilotnet",), ways=("mix",))),
    "laptop": Preset("laptop", collect_frames=18_000, episode_seconds=60, train_frames=10_000,
                     val_frames=2_000, epochs=8, batch_size=128, patience=3, eval_episodes=10,
                     eval_seconds=90, vehicles_count=20, collect_conditions=EVERY_CONDITION, first_run_frames=6_000),
    "paper": Preset("paper", collect_frames=85_000, episode_seconds=120, train_frames=70_000,
                    val_frames=15_000, epochs=20, batch_size=128, patience=4, eval_episodes=10,
                    eval_seconds=300, vehicles_count=20, collect_conditions=EVERY_CONDITION, first_run_frames=28_000),
}


MAX_SEED = 2 ** 31 - 1         # the largest reset seed every command accepts (numpy's and highway-env's)
MAX_SIDE_CAMERA_M = 2.0        # half a lane: further out a side camera sees the next lane's centre
MAX_ITERATIONS = 10            # rounds of Fig. 9's data iterations (--iterations) at most
DAGGER_MIN_ROLLOUTS = 4        # a DAgger round drives at least this many episodes, each on its own seed
MAX_WORKERS = 4                # default simulator processes (collect, the benchmark): one per core, at most this many


def default_workers() -> int:
    """Worker processes of collect and the pipeline's benchmark: one per usable CPU core, at most 4."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(cores, MAX_WORKERS))


def cpu_name() -> str:
    """The CPU kind every stated figure names (bench scripts, notebook headers)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


class PresetError(CourseError, ValueError):
    pass


def get_preset(name: "str | Preset | None" = None, **overrides) -> Preset:
    """The preset called ``name`` (or ``name`` itself if it is a Preset, e.g. a shrunk copy);
    else ``$E2E_COURSE_PRESET``; else ``laptop``. ``overrides`` that are not None replace fields."""
    if isinstance(name, Preset):
        preset = name
    else:
        name = name or os.environ.get(ENV_VAR) or DEFAULT_PRESET
        if name not in PRESETS:
            raise PresetError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}"
                              + (f" (from ${ENV_VAR})" if name == os.environ.get(ENV_VAR) else ""))
        preset = PRESETS[name]
    overrides = {k: v for k, v in overrides.items() if v is not None}
    return replace(preset, **overrides) if overrides else preset


RUN_MARK = "preset.json"       # in a run folder: the preset whose run it holds


def claim_run_folder(folder, preset: Preset) -> Path:
    """Mark ``folder`` as ``preset``'s run folder, or refuse one that holds another preset's run
    (nothing in it is touched); the notebooks and ``e2e-course pipeline`` call it first (notebook 00)."""
    folder, mark = Path(folder), Path(folder) / RUN_MARK
    if mark.is_file():
        held = json.loads(mark.read_text()).get("preset")
        if held != preset.name:
            raise PresetError(f"{shown(folder)} holds a {held!r} run, not a {preset.name!r} one: use "
                              f"runs/{preset.name}/ for the {preset.name!r} preset, or set {ENV_VAR}={held}")
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_json(mark, {"preset": preset.name, "sizes": preset.to_dict()})
    return folder
