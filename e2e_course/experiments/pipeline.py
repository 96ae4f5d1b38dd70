"""The main job: collect -> balance/augment -> train every model -> benchmark -> report.

``e2e-course pipeline --preset quick`` runs everything for real in minutes on a CPU; each stage
leaves its result in ``--out`` and is skipped (or resumed) when the command runs again. The
models are PilotNet from scratch and the transfer models: EfficientNet-Lite0 always (its
ImageNet weights install with the course), VGG-19 (the paper's) whenever its weights are present.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..controls import STEERING_MAX, THROTTLE_MAX
from ..data.dataset import open_dataset
from ..evaluation.benchmark import CONSTANT, EXPERT, level_names, model_spec, run_suite
from ..evaluation.metrics import finite_json
from ..files import atomic_write_json, shown
from ..learn.diagnose import diagnose_checkpoint
from ..learn.train import TrainConfig, prepare_indices
from ..learn.train_one import train_one
from ..learn.weights import cache_path
from ..presets import DEFAULT_VIEW, STEERING_GAIN, THROTTLE_CAP, get_preset
from ..record.collect import collect
from ..record.config import CollectConfig
from ..report.figures import display_name
from ..report.run_report import first_traces, write_report

MODEL_ORDER = ("pilotnet", "efficientnet_lite0", "vgg19")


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


def run_pipeline(out="runs/pipeline", preset=None, seed: int = 0, weights=None, allow_random_init: bool = False,
                 gain: float = STEERING_GAIN, throttle_cap: float = THROTTLE_CAP, levels="standard",
                 view: str = DEFAULT_VIEW, workers: int | None = None, iterations: int = 0, ways=("mix", "dagger"),
                 iteration_levels="cruise,traffic,curves", progress: bool = True, log=print) -> dict:
    """Run (or resume) every stage; returns the combined results and writes ``out/report.md``.
    ``workers``: evaluation processes (default: one per CPU core, at most 4)."""
    import os
    workers = workers or min(os.cpu_count() or 1, 4)
    p, out = get_preset(preset), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log(f"[1/5] collect {p.collect_frames} expert frames ({view} view) -> {shown(out / 'data')}")
    c = collect(out / "data", CollectConfig.from_preset(p, seed=seed, view=view, workers=workers, progress=progress))
    log(f"      {c.frames} frames, {c.episodes} episodes, mix {c.per_strategy}")
    kinds, notes = plan_models(weights, allow_random_init)
    for note in notes:
        log("      NOTE: " + note)
    training = {k: train_one(out / "data", out / k, TrainConfig.from_preset(
                    p, model=k, seed=seed, weights=weights if k == "vgg19" else None,
                    allow_random_init=allow_random_init), progress, log) for k in kinds}
    labels = {k: display_name(k, t["pretrained"]) for k, t in training.items()}
    names = level_names(levels)
    log(f"[3/5] benchmark: {len(training) + 2} drivers x {len(names)} levels ({', '.join(names)}), "
        f"{p.eval_episodes} episodes of {p.eval_seconds:g} s each")
    drivers = {k: model_spec(t["checkpoint"], gain, throttle_cap) for k, t in training.items()}
    drivers.update(expert=EXPERT, constant=CONSTANT)
    suite = run_suite(drivers, names, p, out, view, workers, progress, log)
    log("[4/5] diagnose the models' steering on validation frames")
    diag = diagnostics(out / "data", training, p, seed)
    combined = {"preset": p.name, "view": view, "suite": suite, "training": training, "notes": notes,
                "diagnostics": {k: {kk: v for kk, v in d.items() if not kk.endswith("_steering")} for k, d in diag.items()}}
    atomic_write_json(out / "metrics.json", finite_json(_without_traces(combined)))
    log("[5/5] report")
    info = {"preset": p.name, "view": view, "frames": c.frames, "episodes": c.episodes, "data": "data",
            "eval_episodes": p.eval_episodes, "eval_seconds": p.eval_seconds, "gain": gain, "cap": throttle_cap,
            "baseline_val_loss": baseline_val_loss(open_dataset(out / "data"), p, seed)}
    histories = {k: t["history"] for k, t in training.items()}
    report = write_report(out, info, training, histories, suite, first_traces(suite), diag, notes, labels)
    log(f"      {shown(report)}")
    if iterations:
        from .iterations import run_iterations
        log(f"[+] Fig. 9 over {iterations} rounds of data iteration ({', '.join(ways)})")
        base = {k: t["checkpoint"] for k, t in training.items() if k != "vgg19"}
        combined["iterations"] = run_iterations(out, base, iterations, ways, p, iteration_levels, seed, view,
                                                workers, progress, log)
        log(f"      {shown(out)}/iterations*/report.md")
    return combined


def _without_traces(obj):
    """The results without per-step traces (they stay in eval/<level>/<driver>.json)."""
    if isinstance(obj, dict):
        return {k: _without_traces(v) for k, v in obj.items() if k not in ("first_trace", "history")}
    if isinstance(obj, list):
        return [_without_traces(v) for v in obj]
    return obj
