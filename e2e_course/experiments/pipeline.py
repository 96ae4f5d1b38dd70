"""The main job: collect -> balance/augment -> train every model -> benchmark -> report.

``e2e-course pipeline --preset quick`` runs everything for real in minutes on a CPU; each stage
leaves its result in ``--out`` and is skipped (or resumed) when the command runs again. The
models are PilotNet from scratch and the transfer models: EfficientNet-Lite0 always (its
ImageNet weights install with the course), VGG-19 (the paper's) whenever its weights are present.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..controls import STEERING_MAX, THROTTLE_MAX
from ..data.dataset import open_dataset
from ..evaluation.benchmark import CONSTANT, EXPERT, model_spec, run_suite
from ..evaluation.metrics import EvalConfig, finite_json
from ..files import atomic_write_json, shown
from ..learn.diagnose import diagnose_checkpoint
from ..learn.train import TrainConfig, prepare_indices
from ..learn.train_one import train_one
from ..learn.weights import cache_path
from ..presets import (DEFAULT_VIEW, STEERING_GAIN, THROTTLE_CAP, Fig9Scope, Preset, claim_run_folder,
                       default_workers, get_preset)
from ..record.collect import collect
from ..record.config import CollectConfig
from ..report.figures import display_name
from ..report.run_report import write_report
from ..sim.scenarios import level_names
from .iterations import WAYS, IterationConfig, iterations_folder, run_iterations

MODEL_ORDER = ("pilotnet", "efficientnet_lite0", "vgg19")


@dataclass(frozen=True)
class PipelineConfig:
    """One run of ``e2e-course pipeline`` (the README's main job).

    ``preset`` sizes every stage; ``seed`` seeds the recording and the training; VGG-19 trains with
    its ImageNet ``weights`` (default: torchvision's cache) or, when ``allow_random_init``, with
    random filters; ``gain`` and ``cap`` are the paper's inference rule on the benchmark ``levels``
    (None: the preset's suite), run by ``workers`` processes (None: one per CPU core, at most 4);
    ``iterations`` rounds of each of ``ways`` then improve the data, scored on ``iteration_levels``,
    each later round warm-started from the last one's weights unless ``warm_start`` is False."""

    preset: Preset | str | None = None
    seed: int = 0
    weights: str | None = None
    allow_random_init: bool = False
    gain: float = STEERING_GAIN
    cap: float = THROTTLE_CAP
    levels: str | None = None
    view: str = DEFAULT_VIEW
    workers: int | None = None
    iterations: int = 0
    ways: tuple = WAYS
    iteration_levels: str = Fig9Scope().levels
    warm_start: bool = True
    progress: bool = True

    @property
    def sizes(self) -> Preset:
        return get_preset(self.preset)

    @property
    def worker_count(self) -> int:
        return self.workers or default_workers()

    def evaluation(self) -> EvalConfig:
        return EvalConfig.from_preset(self.sizes, levels=self.levels, gain=self.gain, cap=self.cap, view=self.view,
                                      workers=self.worker_count, progress=self.progress)

    def iteration(self) -> IterationConfig:
        return IterationConfig(rounds=self.iterations, ways=self.ways, levels=self.iteration_levels,
                               preset=self.sizes, seed=self.seed, view=self.view, workers=self.worker_count,
                               progress=self.progress, warm_start=self.warm_start)


def plan_models(weights=None, allow_random_init: bool = False) -> tuple[list, list]:
    """(model kinds to train, notes): VGG-19 only with its ImageNet weights (or, asked for, random filters)."""
    kinds, notes = ["pilotnet", "efficientnet_lite0"], []
    if weights or cache_path().is_file():
        kinds.append("vgg19")
    elif allow_random_init:
        kinds.append("vgg19")
        notes.append("VGG-19 ran with RANDOM FILTERS (no ImageNet weights: `e2e-course fetch-weights` with internet, "
                     "or --weights PATH); its numbers say nothing about transfer learning.")
    else:
        notes.append("VGG-19 skipped: its ImageNet weights are not here (run `e2e-course fetch-weights` with internet, "
                     "or pass --weights PATH). EfficientNet-Lite0 is the transfer model of this run.")
    return kinds, notes


def baseline_val_loss(ds, preset, seed: int) -> float:
    """Validation MSE of always predicting the training frames' mean label: the bar to beat."""
    train_idx, val_idx, _ = prepare_indices(ds, TrainConfig.from_preset(preset, seed=seed))
    y = ds.controls / np.array([STEERING_MAX, THROTTLE_MAX], np.float32)
    return float(((y[val_idx] - y[train_idx].mean(0)) ** 2).mean())


def diagnostics(data, training: dict, preset, seed: int) -> dict:
    """The steering-bias diagnostic of every model on the validation frames."""
    ds = open_dataset(data)
    _, val_idx, _ = prepare_indices(ds, TrainConfig.from_preset(preset, seed=seed))
    return {kind: diagnose_checkpoint(t["checkpoint"], ds, val_idx) for kind, t in training.items()}


def run_pipeline(out="runs/pipeline", config: PipelineConfig = PipelineConfig(), log=print) -> dict:
    """Run (or resume) every stage; returns the combined results and writes ``out/report.md``."""
    sizes, out, view, seed = config.sizes, Path(out), config.view, config.seed
    iteration = config.iteration() if config.iterations else None     # its rounds, ways and levels checked first
    claim_run_folder(out, sizes)
    log(f"[1/5] collect {sizes.collect_frames} expert frames ({view} view) -> {shown(out / 'data')}")
    recorded = collect(out / "data", CollectConfig.from_preset(sizes, seed=seed, view=view, workers=config.workers,
                                                               progress=config.progress))
    log(f"      {recorded.frames} frames, {recorded.episodes} episodes, mix {recorded.per_strategy}")
    kinds, notes = plan_models(config.weights, config.allow_random_init)
    for note in notes:
        log("      NOTE: " + note)
    training = {k: train_one(out / "data", out / k, TrainConfig.from_preset(
                    sizes, model=k, seed=seed, weights=config.weights if k == "vgg19" else None,
                    allow_random_init=config.allow_random_init), config.progress, log) for k in kinds}
    labels = {k: display_name(k, t["pretrained"]) for k, t in training.items()}
    evaluation = config.evaluation()
    names = level_names(evaluation.levels)
    log(f"[3/5] benchmark: {len(training) + 2} drivers x {len(names)} levels ({', '.join(names)}), "
        f"{evaluation.episodes} episodes of {evaluation.seconds:g} s each")
    drivers = {k: model_spec(t["checkpoint"], evaluation.gain, evaluation.cap) for k, t in training.items()}
    drivers.update(expert=EXPERT, constant=CONSTANT)
    suite = run_suite(drivers, evaluation, out, log)
    log("[4/5] diagnose the models' steering on validation frames")
    diag = diagnostics(out / "data", training, sizes, seed)
    combined = {"preset": sizes.name, "view": view, "suite": suite, "training": training, "notes": notes,
                "diagnostics": {k: {kk: v for kk, v in d.items() if not kk.endswith("_steering")} for k, d in diag.items()}}
    atomic_write_json(out / "metrics.json", finite_json(_without_traces(combined)))
    log("[5/5] report")
    info = {"preset": sizes.name, "view": view, "frames": recorded.frames, "episodes": recorded.episodes, "data": "data",
            "eval_episodes": evaluation.episodes, "eval_seconds": evaluation.seconds, "gain": evaluation.gain,
            "cap": evaluation.cap, "baseline_val_loss": baseline_val_loss(open_dataset(out / "data"), sizes, seed)}
    report = write_report(out, info, training, suite, diag, notes, labels)
    log(f"      {shown(report)}")
    if iteration is not None:
        log(f"[+] Fig. 9 over {config.iterations} rounds of data iteration ({', '.join(iteration.ways)})")
        base = {k: t["checkpoint"] for k, t in training.items() if k != "vgg19"}
        combined["iterations"] = run_iterations(out, base, iteration, log)
        log(f"      {shown(iterations_folder(out, iteration.levels, base, iteration.warm_start) / 'report.md')}")
    return combined


def _without_traces(obj):
    """The results without per-step traces (they stay in eval/<level>/<driver>.json)."""
    if isinstance(obj, dict):
        return {k: _without_traces(v) for k, v in obj.items() if k not in ("first_trace", "history")}
    if isinstance(obj, list):
        return [_without_traces(v) for v in obj]
    return obj
