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
import math
import multiprocessing
import shutil
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict
from pathlib import Path

import torch

from ..drive.backends import make_backend
from ..drive.drivers import ConstantDriver
from ..drive.drivers.expert import ExpertDriver
from ..drive.drivers.model import ModelDriver
from ..drive.lockstep import auto_batch, check_count
from ..errors import CourseError
from ..explain.maps import Explainer
from ..files import atomic_write_json, file_sha256
from ..presets import CONSTANT_THROTTLE, STEERING_GAIN, THROTTLE_CAP
from ..progress import progress_bar
from ..sim.scenarios import LEVELS, level_names, level_scenario
from .metrics import EpisodeMetrics, EvalConfig, FailureGallery, aggregate, finite_json, score_episodes

# Results are kept and resumed only when their settings match; this number changes with what a
# result holds, so files written before (without intervals or the failures column) are redone.
RESULTS_FORMAT = 2


class DriverSpecError(CourseError, ValueError):
    """A driver spec of an unknown kind."""


class WorkerDiedError(CourseError, RuntimeError):
    """A worker process of the suite ended without a result (killed, out of memory)."""


# -- drivers described as data, so worker processes can build them ----------------------------------
def model_spec(checkpoint, gain: float = STEERING_GAIN, cap: float = THROTTLE_CAP, batch: int | None = None) -> dict:
    """``batch``: episodes driven side by side (None: :func:`~e2e_course.drive.lockstep.auto_batch`)."""
    spec = {"kind": "model", "checkpoint": str(checkpoint), "gain": gain, "cap": cap}
    return {**spec, "batch": check_count(batch, "batch")} if batch is not None else spec


EXPERT = {"kind": "expert"}
CONSTANT = {"kind": "constant", "throttle": CONSTANT_THROTTLE}


def make_driver(spec: dict, threads: int | None = None):
    """A driver from its spec: ``{"kind": "model", "checkpoint": ...}``, ``expert`` or ``constant``."""
    if spec["kind"] == "model":
        return ModelDriver(spec["checkpoint"], steering_gain=spec.get("gain", STEERING_GAIN),
                           throttle_cap=spec.get("cap", THROTTLE_CAP), cpu_threads=threads)
    if spec["kind"] == "expert":
        return ExpertDriver(mix="100,0,0", seed=spec.get("seed", 0))
    if spec["kind"] == "constant":
        return ConstantDriver(0.0, spec.get("throttle", CONSTANT_THROTTLE))
    raise DriverSpecError(f"unknown driver kind {spec['kind']!r}; expected model, expert or constant")


# -- one (driver, level) job ------------------------------------------------------------------------
def run_job(job: dict) -> dict:
    """Drive one driver on one level's seeds, ``job["batch"]`` (or its spec's) episodes side by side (None: chosen
    by :func:`~e2e_course.drive.lockstep.auto_batch`); returns the metrics (and saves its failure
    gallery). With ``job["episodes"]`` (a folder) each episode is written there as it ends, and a
    job that runs again drives only the seeds not written yet."""

    if job["spec"]["kind"] == "model" and not job.get("frames", True):
        raise ValueError(f"job {job['driver']!r}: frames=False gives black frames, and a model driving on them "
                         "is blind")
    if job.get("threads"):
        torch.set_num_threads(job["threads"])
    t0 = time.perf_counter()
    config: EvalConfig = job["config"]
    kept = load_episodes(job)
    todo = [s for s in job["seeds"] if s not in kept]
    backends = [make_backend("highway", scenario=job["scenario"], view=job["view"], frames=job.get("frames", True))]
    driver = make_driver(job["spec"], job.get("threads"))
    gallery = FailureGallery(job["gallery"], job["driver"], backends[0].fps, saliency=gallery_saliency(job, driver)) \
        if job.get("gallery") else None
    batch = job.get("batch") or job["spec"].get("batch") or config.batch or \
        auto_batch(driver, backends[0].frame_shape, len(todo))
    backends += [make_backend("highway", scenario=job["scenario"], view=job["view"], frames=job.get("frames", True))
                 for _ in range(min(batch, len(todo)) - 1)]

    def ended(row, summary, arrays):
        kept[row.seed] = episode_record(job, row, arrays, gallery)
    try:
        score_episodes(driver, backends, todo, config.seconds, [gallery] if gallery else [], ended)
    finally:
        for backend in backends:
            backend.close()
    records = [kept[s] for s in job["seeds"]]
    m = aggregate([EpisodeMetrics(**r["metrics"]) for r in records])
    m["first_trace"] = records[0]["trace"]
    m["gallery"] = [g for r in records for g in r["gallery"]]
    m["batch"], m["wall_seconds"] = batch, time.perf_counter() - t0
    return m


def episode_record(job: dict, row: EpisodeMetrics, arrays: dict, gallery) -> dict:
    """One episode's result as the job keeps it (written under ``job["episodes"]`` if given)."""
    record = {"settings": job.get("settings"), "metrics": asdict(row),
              "gallery": [g for g in (gallery.saved if gallery else []) if g["seed"] == row.seed],
              "trace": {k: v.tolist() for k, v in arrays.items()} if row.seed == job["seeds"][0] else None}
    if job.get("episodes"):
        path = Path(job["episodes"]) / f"{row.seed}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(path, finite_json(record))
    return record


def load_episodes(job: dict) -> dict:
    """{seed: record} of the job's episodes written earlier with the same settings."""
    folder = Path(job["episodes"]) if job.get("episodes") else None
    kept = {}
    for seed in job["seeds"] if folder is not None and folder.is_dir() else ():
        path = folder / f"{seed}.json"
        try:
            record = json.loads(path.read_text()) if path.is_file() else None
        except json.JSONDecodeError:
            record = None
        if record is not None and record.get("settings") == json.loads(json.dumps(job.get("settings"))):
            record["metrics"] = {k: math.nan if v is None else v for k, v in record["metrics"].items()}
            kept[seed] = record
    return kept


def gallery_saliency(job: dict, driver):
    """With ``job["saliency"]`` (a method name, notebook 06) and a model driving: the overlay a
    failure gallery draws its second row with, the maps of the last frames before the failure."""
    if not job.get("saliency") or not hasattr(driver, "config"):
        return None
    return Explainer.from_driver(driver, job["saliency"])


def job_settings(level: str, config: EvalConfig, spec: dict) -> dict:
    """What a result depends on; a model is named by its checkpoint's content, not its path."""
    driver = {k: v for k, v in spec.items() if k != "batch"}       # how many side by side: same results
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

    names = level_names(config.levels)
    check_count(config.workers, "workers")
    if config.batch is not None:
        check_count(config.batch, "batch")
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
                         "gallery": str(out / "gallery" / level) if out else None, "batch": spec.get("batch"),
                         "episodes": str(path.with_suffix(".episodes")) if path else None,
                         "threads": 1 if config.workers > 1 else None, "settings": settings, "path": path})
    if log and len(jobs) < len(names) * len(drivers):
        log(f"      {len(names) * len(drivers) - len(jobs)} (driver, level) results evaluated earlier, kept")
    bar = progress_bar(total=len(jobs), desc="benchmark", unit="job", disable=not config.progress or not jobs)
    for job, metrics in _run_all(jobs, config.workers):
        metrics["settings"], metrics["level"] = job["settings"], job["level"]
        if job["path"] is not None:
            job["path"].parent.mkdir(parents=True, exist_ok=True)
            atomic_write_json(job["path"], finite_json(metrics))
            shutil.rmtree(job["episodes"], ignore_errors=True)      # now kept in the job's result
        results[job["level"]]["drivers"][job["driver"]] = metrics
        bar.set_postfix(level=job["level"], driver=job["driver"])
        bar.update(1)
    bar.close()
    for res in results.values():       # in the order the drivers were given, whichever job finished first
        res["drivers"] = {d: res["drivers"][d] for d in drivers if d in res["drivers"]}
    suite = config.levels if isinstance(config.levels, str) else ",".join(names)
    return {"suite": suite, "preset": config.preset, "view": config.view, "levels": results}


def _run_all(jobs: list, workers: int):
    """(job, metrics) as each job finishes, in worker processes when ``workers > 1``; a worker that
    dies is reported once the others are done, with the seed each unfinished job was on."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield job, run_job(_portable(job))
        return
    broken = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(run_job, _portable(job)): job for job in jobs}
        for f in as_completed(futures):
            try:
                metrics = f.result()
            except BrokenProcessPool:
                broken.append(futures[f])
                continue
            yield futures[f], metrics
    if broken:
        raise WorkerDiedError("a benchmark worker died; run again to resume from the episodes written: "
                              + "; ".join(unfinished(job) for job in broken))


def unfinished(job: dict) -> str:
    """``(driver, level) at seed S (n of N episodes written)``: the first seed not written was being driven."""
    kept = load_episodes(_portable(job))
    todo = [s for s in job["seeds"] if s not in kept]
    return f"({job['driver']}, {job['level']}) at seed {todo[0] if todo else '-'} " \
           f"({len(kept)} of {len(job['seeds'])} episodes written)"


def _portable(job: dict) -> dict:
    return {k: v for k, v in job.items() if k != "path"}


def _load_done(path, settings: dict):
    """An earlier result at ``path`` if it was made with the same settings (else it is redone)."""
    if path is None or not path.is_file():
        return None
    try:
        done = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    return done if done.get("settings") == json.loads(json.dumps(settings)) else None
