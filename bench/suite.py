"""The benchmark's closed loop at the simulator's speed: episodes driven in lockstep against one at a
time, beside the floor, side by side in one run (README, Scale; notebook 04 quotes it).

    nice python bench/suite.py [--run runs/laptop] [--steps 60] [--rounds 2] [--batch K]

For PilotNet and EfficientNet-Lite0, one worker on 1 CPU thread (as the suite's workers run):

* ``one at a time``: K episodes of ``--steps`` steps on the ``cruise`` level, one after the other
  (:func:`~e2e_course.drive.lockstep.run_lockstep` with one backend, which is ``run_episode``);
* ``lockstep``: the same K episodes side by side, one batched forward per step (K from
  :func:`~e2e_course.drive.lockstep.auto_batch` unless ``--batch`` is given);
* ``floor``: 1 / (bare highway-env step with its dashcam render + the batched forward at K / K), the
  cost no closed loop can go under. Target: lockstep >= 0.8x its floor.

Each driver runs its forward as the benchmark does (ONNX Runtime for the models in
``ONNX_RUNTIME_MODELS``; bench/onnx_runtime.py compares it with torch). Rounds are interleaved;
the table shows medians.
``--run`` takes ``<run>/<kind>/best.pt``; otherwise a tiny checkpoint is trained on the sample
dataset (speed does not depend on how well it drives).
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import torch

from e2e_course.controls import Controls
from e2e_course.drive.backends import make_backend
from e2e_course.drive.drivers.model import ModelDriver
from e2e_course.drive.lockstep import auto_batch, run_lockstep
from e2e_course.drive.loop import EpisodeRules
from e2e_course.learn.train import TrainConfig
from e2e_course.learn.train_one import train_one
from e2e_course.presets import get_preset
from e2e_course.report.figures import display_name
from e2e_course.sim.scenarios import LEVELS, level_scenario

KINDS = ("pilotnet", "efficientnet_lite0")


LAPTOP = get_preset("laptop")


def checkpoint(kind: str, run: Path | None, scratch: Path) -> Path:
    if run is not None and (run / kind / "best.pt").is_file():
        return run / kind / "best.pt"
    config = TrainConfig.from_preset("quick", model=kind, epochs=1, train_frames=300, val_frames=60, seed=0)
    return Path(train_one("datasets/sample", scratch / kind, config, progress=False, log=lambda *a: None)["checkpoint"])


def backends(k: int, scenario: dict) -> list:
    return [make_backend("highway", scenario=scenario, view="dashcam") for _ in range(k)]


def loop_steps_per_s(driver, lanes: list, seeds: list, steps: int) -> float:
    t0 = time.perf_counter()
    summaries = run_lockstep(lanes, driver, seeds, EpisodeRules(max_steps=steps, on_failure="reset"))
    return sum(s.steps for s in summaries) / (time.perf_counter() - t0)


def sim_step_ms(backend, seed: int, steps: int) -> float:
    """Bare highway-env step with its dashcam render, a constant command (the failures reset)."""
    backend.reset(seed=seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        obs = backend.step(Controls(0.0, 23.0))
        if obs.status.collided or obs.status.out_of_lane:
            backend.intervene()
    return (time.perf_counter() - t0) * 1000.0 / steps


def forward_ms(driver, frames: list, repeats: int = 5) -> float:
    """The batched forward (pre-processing included) per frame, fastest of ``repeats``."""
    driver.predict_batch(frames)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        driver.predict_batch(frames)
        best = min(best, time.perf_counter() - t0)
    return best * 1000.0 / len(frames)


def measure(kind: str, ckpt: Path, args, scenario: dict) -> dict:
    driver = ModelDriver(ckpt, cpu_threads=1)
    k = args.batch or auto_batch(driver, (88, 200, 3), 8)
    seeds = LEVELS["cruise"].seeds(k)
    lanes = backends(k, scenario)
    frames = [lanes[0].reset(seed=s).frame for s in seeds]
    rows: dict[str, list] = {}
    for r in range(args.rounds):
        order = ["one", "lockstep", "floor"] if r % 2 == 0 else ["floor", "lockstep", "one"]
        for what in order:
            if what == "one":
                rows.setdefault(what, []).append(loop_steps_per_s(driver, lanes[:1], seeds, args.steps))
            elif what == "lockstep":
                rows.setdefault(what, []).append(loop_steps_per_s(driver, lanes, seeds, args.steps))
            else:
                sim = sim_step_ms(lanes[0], seeds[0], args.steps)
                fwd = forward_ms(driver, frames)
                rows.setdefault("sim_ms", []).append(sim)
                rows.setdefault("fwd_ms", []).append(fwd)
                rows.setdefault(what, []).append(1000.0 / (sim + fwd))
    for lane in lanes:
        lane.close()
    return {"kind": kind, "k": k, **{n: statistics.median(v) for n, v in rows.items()}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--run", type=Path, default=None, help="a run folder with <kind>/best.pt")
    p.add_argument("--steps", type=int, default=60, help="steps per episode (default 60)")
    p.add_argument("--rounds", type=int, default=2, help="interleaved rounds (default 2)")
    p.add_argument("--batch", type=int, default=None, help="episodes side by side (default: auto_batch)")
    args = p.parse_args()
    torch.set_num_threads(1)
    scenario = level_scenario("cruise", LAPTOP.vehicles_count, LAPTOP.eval_seconds)
    cpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    cpu = next((line.split(":", 1)[1].strip() for line in cpu.splitlines() if line.startswith("Model name")), "?")
    print(f"CPU {cpu}; 1 thread; cruise level, laptop traffic; {args.steps} steps per episode; "
          f"medians of {args.rounds} rounds")
    with tempfile.TemporaryDirectory() as scratch:
        results = [measure(kind, checkpoint(kind, args.run, Path(scratch)), args, scenario) for kind in KINDS]
    print("\n| model | K | one at a time (steps/s) | lockstep (steps/s) | floor (steps/s) | lockstep / one | "
          "lockstep / floor | sim step + render (ms) | forward at K, per frame (ms) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        print(f"| {display_name(r['kind'])} | {r['k']} | {r['one']:.1f} | {r['lockstep']:.1f} | {r['floor']:.1f} | "
              f"{r['lockstep'] / r['one']:.2f}x | {r['lockstep'] / r['floor']:.2f}x | {r['sim_ms']:.1f} | "
              f"{r['fwd_ms']:.1f} |")


if __name__ == "__main__":
    main()
