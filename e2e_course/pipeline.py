"""The main job: collect -> balance/augment -> train both models -> evaluate -> report.

``e2e-course pipeline --preset quick`` runs everything for real in minutes on a CPU; each
stage leaves its result in ``--out`` and is skipped (or resumed) when the command runs again.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .files import atomic_write_json
from .presets import EVAL_SEED_BASE, STEERING_GAIN, THROTTLE_CAP, get_preset

MODELS = ("pilotnet", "vgg19")


def _done(path: Path):
    return json.loads(path.read_text()) if path.is_file() else None


def _vgg_weights(weights, allow_random_init: bool) -> tuple[bool, str | None]:
    """(train vgg19?, note). ImageNet weights from --weights, the cache, or a download."""
    from .weights import WeightsMissing, cache_path, fetch_weights
    if weights or cache_path().is_file():
        return True, None
    try:
        fetch_weights(timeout=15, progress=False)
        return True, None
    except WeightsMissing as exc:
        if allow_random_init:
            return True, ("VGG-19 ran with RANDOM frozen conv filters because ImageNet weights are missing "
                          f"({str(exc).split(';')[0]}). Its numbers say nothing about transfer learning; "
                          "run `e2e-course fetch-weights` with internet access and run the pipeline again.")
        return False, ("VGG-19 skipped: no ImageNet weights here (offline). Run `e2e-course fetch-weights` "
                       "with internet access, or pass --weights PATH, or --allow-random-init to exercise "
                       "the code with random filters.")


def run_pipeline(out="runs/pipeline", preset=None, seed: int = 0, weights=None, allow_random_init: bool = False,
                 gain: float = STEERING_GAIN, throttle_cap: float = THROTTLE_CAP, progress: bool = True,
                 log=print) -> dict:
    """Run (or resume) every stage; returns the combined metrics and writes ``out/report.md``."""
    from .backends import make_backend
    from .collect import collect
    from .drivers import ConstantDriver
    from .drivers.expert import ExpertDriver
    from .drivers.model import ModelDriver
    from .evaluate import evaluate, finite_json
    from .report import write_report
    from .train import load_history, train
    p = get_preset(preset)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []

    log(f"[1/4] collect {p.collect_frames} expert frames -> {out / 'data'}")
    c = collect(out / "data", frames=p.collect_frames, seed=seed, preset=p, progress=progress)
    log(f"      {c.frames} frames, {c.episodes} episodes, mix {c.per_strategy}")

    train_vgg, note = _vgg_weights(weights, allow_random_init)
    if note:
        notes.append(note)
        log("      NOTE: " + note)
    training = {}
    for kind in MODELS:
        run_dir = out / kind
        if kind == "vgg19" and not train_vgg:
            continue
        done = _done(run_dir / "pipeline_done.json")
        if done is None:
            log(f"[2/4] train {kind} -> {run_dir}")
            r = train(out / "data", kind, run_dir, preset=p, resume=(run_dir / "last.pt").exists(), weights=weights,
                      allow_random_init=allow_random_init, seed=seed, progress=progress, log=log)
            rs, rt = r.best_rmse
            done = {"best_epoch": r.best_epoch, "best_val_loss": r.best_val_loss, "rmse_steering": rs,
                    "rmse_throttle": rt, "trainable": r.trainable_params, "frozen": r.frozen_params,
                    "seconds": r.wall_seconds, "stopped": r.stopped, "checkpoint": str(r.best_checkpoint)}
            atomic_write_json(run_dir / "pipeline_done.json", done)
        else:
            log(f"[2/4] train {kind}: done earlier (best epoch {done['best_epoch']}), skipped")
        training[kind] = done

    log(f"[3/4] evaluate on {p.eval_episodes} held-out episodes of {p.eval_seconds:g} s")
    backend = make_backend("highway", scenario={"vehicles_count": p.vehicles_count, "duration": p.eval_seconds + 5})
    drivers = {kind: (lambda kind=kind: ModelDriver(training[kind]["checkpoint"], gain, throttle_cap))
               for kind in training}
    drivers["expert"] = lambda: ExpertDriver(mix="100,0,0", seed=seed)
    drivers["constant"] = ConstantDriver
    metrics, traces = {}, {}
    (out / "eval").mkdir(exist_ok=True)
    for name, make in drivers.items():
        path = out / "eval" / f"{name}.json"
        m = _done(path)
        if m is None:
            m = evaluate(make(), backend, episodes=p.eval_episodes, seed=EVAL_SEED_BASE, duration=p.eval_seconds,
                         progress=progress, keep_traces=True, desc=f"evaluate {name}")
            t = m.pop("traces")[0]
            m["first_trace"] = {k: v.tolist() for k, v in t.items()}
            atomic_write_json(path, finite_json(m))
        else:
            log(f"      {name}: evaluated earlier ({path}), skipped")
        metrics[name] = m
        traces[name] = {k: np.asarray(v, float) for k, v in m["first_trace"].items()}
        log(f"      {name:9s} median TTF {m['median_time_to_failure_s']:.1f} s, autonomy {m['autonomy_percent']:.1f} %, "
            f"collisions {m['collisions']}, departures {m['lane_departures']}")
    combined = {"preset": p.name, "drivers": {k: {kk: vv for kk, vv in v.items() if kk != "first_trace"}
                                              for k, v in metrics.items()}, "training": training, "notes": notes}
    atomic_write_json(out / "metrics.json", finite_json(combined))

    log("[4/4] report")
    histories = {kind: load_history(out / kind) for kind in training}
    info = {"preset": p.name, "frames": c.frames, "episodes": c.episodes, "data": str(out / "data"),
            "eval_episodes": p.eval_episodes, "eval_seconds": p.eval_seconds, "eval_seed": EVAL_SEED_BASE,
            "gain": gain, "cap": throttle_cap, "training": training}
    report = write_report(out, info, histories, metrics, traces, notes)
    log(f"      {report}")
    return combined
