"""A benchmark that separates drivers: the named levels of the scenario table
(:data:`~e2e_course.sim.scenarios.LEVELS`), each with its own held-out seeds, run for every
driver and scored with intervals (notebook 04; ``e2e-course evaluate --suite``).

The scripted expert drives every level (a test checks >= 99 % autonomy) and the constant
driver fails on every one, so each level measures something a driver can learn. A suite runs
(driver, level) jobs, in parallel worker processes if asked, and keeps each result, with its
intervals, as ``eval/<level>/<driver>.json`` so a run that is stopped resumes.
"""
from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path

from ..drive.backends import make_backend
from ..drive.drivers import ConstantDriver
from ..drive.drivers.expert import ExpertDriver
from ..errors import CourseError
from ..explain.maps import Explainer
from ..files import atomic_write_json, file_sha256
from ..presets import CONSTANT_THROTTLE, STEERING_GAIN, THROTTLE_CAP
from ..sim.scenarios import LEVELS, level_names, level_scenario
from .metrics import EvalConfig, FailureGallery, evaluate, finite_json

# Results are kept and resumed only when their settings match; this number changes with what a
# result holds, so files written before (without intervals or the failures column) are redone.
RESULTS_FORMAT = 2


class DriverSpecError(CourseError, ValueError):
    """A driver spec of an unknown kind."""


# -- drivers described as data, so worker processes can build them ----------------------------------
def model_spec(checkpoint, gain: float = STEERING_GAIN, cap: float = THROTTLE_CAP) -> dict:
    return {"kind": "model", "checkpoint": str(checkpoint), "gain": gain, "cap": cap}


EXPERT = {"kind": "expert"}
CONSTANT = {"kind": "constant", "throttle": CONSTANT_THROTTLE}


def make_driver(spec: dict, threads: int | None = None):
    """A driver from its spec: ``{"kind": "model", "checkpoint": ...}``, ``expert`` or ``constant``."""
    if spec["kind"] == "model":
        from ..drive.drivers.model import ModelDriver
        return ModelDriver(spec["checkpoint"], steering_gain=spec.get("gain", STEERING_GAIN),
                           throttle_cap=spec.get("cap", THROTTLE_CAP), cpu_threads=threads)
    if spec["kind"] == "expert":
        return ExpertDriver(mix="100,0,0", seed=spec.get("seed", 0))
    if spec["kind"] == "constant":
        return ConstantDriver(0.0, spec.get("throttle", CONSTANT_THROTTLE))
    raise DriverSpecError(f"unknown driver kind {spec['kind']!r}; expected model, expert or constant")


# -- one (driver, level) job ------------------------------------------------------------------------
def run_job(job: dict) -> dict:
    """Drive one driver on one level's seeds; returns the metrics (and saves its failure gallery)."""
    import numpy as np
    import torch

    if job.get("threads"):
        torch.set_num_threads(job["threads"])
    backend = make_backend("highway", scenario=job["scenario"], view=job["view"], render=job.get("frames", True))
    driver = make_driver(job["spec"], job.get("threads"))
    gallery = FailureGallery(job["gallery"], job["driver"], backend.fps, saliency=gallery_saliency(job, driver)) \
        if job.get("gallery") else None
    t0 = time.perf_counter()
    config = replace(job["config"], episodes=len(job["seeds"]), seed=job["seeds"][0], progress=False)
    m = evaluate(driver, backend, config, observers=[gallery] if gallery else [], keep_traces=True)
    backend.close()
    m["first_trace"] = {k: np.asarray(v).tolist() for k, v in m.pop("traces")[0].items()}
    m["gallery"] = gallery.saved if gallery else []
    m["wall_seconds"] = time.perf_counter() - t0
    return m


def gallery_saliency(job: dict, driver):
    """With ``job["saliency"]`` (a method name, notebook 06) and a model driving: the overlay a
    failure gallery draws its second row with, the maps of the last frames before the failure."""
    if not job.get("saliency") or not hasattr(driver, "config"):
        return None
    return Explainer.from_driver(driver, job["saliency"])


def job_settings(level: str, config: EvalConfig, spec: dict) -> dict:
    """What a result depends on; a model is named by its checkpoint's content, not its path."""
    driver = dict(spec)
    if "checkpoint" in driver:
        driver["checkpoint"] = "sha256:" + file_sha256(driver["checkpoint"])[:16]
    return {"level": level, "scenario": level_scenario(level, config.vehicles_count, config.seconds),
            "seeds": LEVELS[level].seeds(config.episodes), "duration_s": config.seconds, "view": config.view,
            "driver": driver, "preset": config.preset, "results_format": RESULTS_FORMAT}


# -- a suite ------------------------------------------------------------------------------------------
def run_suite(drivers: dict, config: EvalConfig, out=None, log=print) -> dict:
    """Every driver (name -> spec) on every level of ``config.levels``; results kept under
    ``out/eval`` and resumed.

    Returns ``{"suite", "preset", "view", "levels": {level: {"settings", "drivers": {name: metrics}}}}``.
    """
    from tqdm.auto import tqdm

    names = level_names(config.levels)
    out = Path(out) if out is not None else None
    results = {n: {"settings": {k: v for k, v in job_settings(n, config, EXPERT).items() if k != "driver"},
                   "drivers": {}} for n in names}
    jobs = []
    for level in names:
        for name, spec in drivers.items():
            settings = job_settings(level, config, spec)
            path = out / "eval" / level / f"{name}.json" if out else None
            done = _load_done(path, settings)
            if done is not None:
                results[level]["drivers"][name] = done
                continue
            jobs.append({"driver": name, "spec": spec, "level": level, "scenario": settings["scenario"],
                         "view": config.view, "seeds": settings["seeds"], "config": config,
                         "gallery": str(out / "gallery" / level) if out else None,
                         "threads": 1 if config.workers > 1 else None, "settings": settings, "path": path})
    if log and len(jobs) < len(names) * len(drivers):
        log(f"      {len(names) * len(drivers) - len(jobs)} (driver, level) results evaluated earlier, kept")
    bar = tqdm(total=len(jobs), desc="benchmark", unit="job", disable=not config.progress or not jobs)
    for job, metrics in _run_all(jobs, config.workers):
        metrics["settings"], metrics["level"] = job["settings"], job["level"]
        if job["path"] is not None:
            job["path"].parent.mkdir(parents=True, exist_ok=True)
            atomic_write_json(job["path"], finite_json(metrics))
        results[job["level"]]["drivers"][job["driver"]] = metrics
        bar.set_postfix(level=job["level"], driver=job["driver"])
        bar.update(1)
    bar.close()
    for res in results.values():       # in the order the drivers were given, whichever job finished first
        res["drivers"] = {d: res["drivers"][d] for d in drivers if d in res["drivers"]}
    suite = config.levels if isinstance(config.levels, str) else ",".join(names)
    return {"suite": suite, "preset": config.preset, "view": config.view, "levels": results}


def _run_all(jobs: list, workers: int):
    """(job, metrics) as each job finishes, in worker processes when ``workers > 1``."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield job, run_job(_portable(job))
        return
    import multiprocessing
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(run_job, _portable(job)): job for job in jobs}
        for f in as_completed(futures):
            yield futures[f], f.result()


def _portable(job: dict) -> dict:
    return {k: v for k, v in job.items() if k not in ("path", "settings")}


def _load_done(path, settings: dict):
    """An earlier result at ``path`` if it was made with the same settings (else it is redone)."""
    if path is None or not path.is_file():
        return None
    try:
        done = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    return done if done.get("settings") == json.loads(json.dumps(settings)) else None
