"""A DAgger round's rollouts: the model drives several episodes on their own seeds, in the
conditions of the levels it failed on, and the expert labels every frame (notebook 04).

The episodes of a level are driven side by side (:func:`~e2e_course.drive.lockstep.run_lockstep`):
one batched forward of the model per step for all of them, each episode with its own expert, its
own beta draws and its own recorder lane (its own episode number); every lane commits to the one
dataset folder, atomically, and a stopped round resumes with the seeds it has not recorded yet.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..data.dataset import read_manifest_if_any
from ..drive.backends import make_backend
from ..drive.drivers.dagger import DaggerDriver
from ..drive.drivers.expert import ExpertDriver
from ..drive.drivers.model import ModelDriver
from ..drive.lockstep import auto_batch, check_count, run_lockstep
from ..drive.loop import EpisodeRules
from ..presets import DEFAULT_VIEW
from ..record.recorder import DatasetRecorder
from ..sim.scenarios import level_scenario

LABEL_MODE = "the expert labels every frame the model visits"


@dataclass(frozen=True)
class DaggerPlan:
    """One model's rollouts in a DAgger round: ``levels`` {level: episodes} of ``seconds`` each, on
    seeds ``first_seed, first_seed + 1, ...`` (level after level), in ``vehicles_count`` cars of
    traffic; the expert's controls run with probability ``beta``; ``batch`` episodes side by side
    (None: :func:`~e2e_course.drive.lockstep.auto_batch` from the model's cost)."""

    checkpoint: str
    levels: dict
    seconds: float
    beta: float
    first_seed: int
    vehicles_count: int
    view: str = DEFAULT_VIEW
    batch: int | None = None
    schedule: str = "beta = 0.5^round"

    def __post_init__(self):
        check_count(self.batch, "batch")

    def seeds(self) -> dict:
        """{level: its seeds}, consecutive over the levels in their order."""
        out, seed = {}, self.first_seed
        for level, n in self.levels.items():
            out[level], seed = list(range(seed, seed + n)), seed + n
        return out

    def settings(self) -> dict:
        """What the dataset's manifest notes about the round."""
        return {"view": self.view, "driver": "dagger", "beta": self.beta, "beta_schedule": self.schedule,
                "model": str(self.checkpoint), "label_mode": LABEL_MODE, "rollouts": dict(self.levels),
                "planned_seeds": self.seeds(), "episode_seconds": self.seconds,
                "scenarios": {level: level_scenario(level, self.vehicles_count, self.seconds) for level in self.levels}}


def recorded_seeds(out: Path) -> set:
    """Seeds the dataset at ``out`` holds an episode of (none when there is no dataset yet)."""
    manifest = read_manifest_if_any(out)
    return set(manifest["seeds"]) if manifest else set()


def next_episode(out: Path) -> int:
    manifest = read_manifest_if_any(out)
    return max((e["episode"] for e in (manifest or {}).get("episodes", [])), default=-1) + 1


def record_dagger(out, plan: DaggerPlan) -> Path:
    """Drive ``plan``'s rollouts, recording every frame into ``out`` with the expert's label
    (strategy ``dagger``); the seeds ``out`` holds already are not driven again."""
    out = Path(out)
    done = recorded_seeds(out)
    todo = {level: [s for s in seeds if s not in done] for level, seeds in plan.seeds().items()}
    todo = {level: seeds for level, seeds in todo.items() if seeds}
    if not todo:
        return out
    model = ModelDriver(plan.checkpoint)
    recorder = None
    try:
        for level, seeds in todo.items():
            backends = [make_backend("highway", scenario=level_scenario(level, plan.vehicles_count, plan.seconds),
                                     view=plan.view)]
            try:
                recorder = recorder or DatasetRecorder(out, backends[0].frame_shape, backends[0].name,
                                                       backends[0].fps, extra=plan.settings())
                recorder.episode_tags, recorder.first_episode = {"level": level}, next_episode(out)
                lanes = min(plan.batch or auto_batch(model, backends[0].frame_shape, len(seeds)), len(seeds))
                recorder.extra.setdefault("side_by_side", {})[level] = lanes      # episodes a step decided for
                backends += [make_backend("highway", scenario=level_scenario(level, plan.vehicles_count, plan.seconds),
                                          view=plan.view) for _ in range(lanes - 1)]
                driver = DaggerDriver(model, ExpertDriver(mix="100,0,0"), plan.beta)   # no backend of another level held
                run_lockstep(backends, driver, seeds, EpisodeRules(duration=plan.seconds, on_failure="reset"),
                             [recorder])
            finally:
                for backend in backends:
                    backend.close()
    finally:
        if recorder is not None:
            recorder.close()
    return out
