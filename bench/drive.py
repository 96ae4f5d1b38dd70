"""Closed-loop inference speed of every model, side by side in one run (notebook 04 quotes it).

    nice python bench/drive.py [--run runs/laptop] [--steps 150] [--rounds 3] [--reps 100] [--view dashcam]

1. loop FPS: ``run_episode`` on the course scenario (same seed, same traffic) with the expert
   (physics + camera + a cheap driver: the reference), then PilotNet, EfficientNet-Lite0 and
   VGG-19 through :class:`~e2e_course.drive.drivers.model.ModelDriver` (pre-processing, forward, gain, cap);
2. model latency at batch 1: the forward pass alone on a pre-processed frame, and
   ``ModelDriver.act`` (pre-processing included), p50 / p95.

Each model with 1 CPU thread and with torch's default. Repetitions are interleaved (order
reversed every other round); the table shows medians. ``--run`` takes the trained checkpoints
of a run folder (``<run>/<kind>/best.pt``); otherwise freshly initialised models are saved the
way training saves them (EfficientNet-Lite0 with its packaged ImageNet weights, VGG-19 with
random filters: speed does not depend on weight values). Target: >= 30 FPS closed loop.
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.learn.checkpoint import make_meta, save_checkpoint
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.drivers.model import ModelDriver
from e2e_course.report.figures import display_name
from e2e_course.drive.loop import run_episode
from e2e_course.learn.models import MODEL_KINDS, build_model, is_transfer
from e2e_course.data.preprocess import preprocess
from e2e_course.sim.scenarios import EVAL_SEED_BASE
from e2e_course.learn.train import preprocess_for


class _Frames:
    """Just enough of a dataset for preprocess_for: its frame shape and view."""

    def __init__(self, frame_shape, view):
        self.frame_shape, self.manifest = tuple(frame_shape), {"settings": {"view": view}, "backend": "highway"}


def untrained_checkpoint(kind: str, folder: Path, frame_shape, view: str) -> Path:
    """A freshly initialised model saved like train() saves one (meta from make_meta)."""
    from e2e_course.learn.weights import load_backbone_weights, random_backbone
    torch.manual_seed(0)
    model = build_model(kind)
    info = None
    if is_transfer(model):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            info = random_backbone(model) if kind == "vgg19" else load_backbone_weights(model)
    config = preprocess_for(kind, _Frames(frame_shape, view))
    meta = make_meta(model, config.to_dict(), "untrained", 0, float("nan"), frame_shape=list(frame_shape),
                     backend="highway", view=view, weights=info.identity if info else None,
                     backbone_weights=info.to_dict() if info else None)
    return save_checkpoint(folder / f"{kind}-untrained.pt", model, meta)


def loop_fps(backend, driver, steps: int, seed: int) -> float:
    s = run_episode(backend, driver, [], seed=seed, max_steps=steps, on_failure="reset")
    return s.steps / s.wall_seconds


@torch.inference_mode()
def forward_ms(driver: ModelDriver, frame: np.ndarray, reps: int) -> list[float]:
    x = preprocess(frame, driver.config)[None].to(driver.device)
    driver.model(x)                                   # warm-up
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        driver.model(x)
        out.append((time.perf_counter() - t0) * 1000)
    return out


def act_ms(driver: ModelDriver, obs, reps: int) -> list[float]:
    driver.act(obs)
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        driver.act(obs)
        out.append((time.perf_counter() - t0) * 1000)
    return out


def pct(v, q) -> float:
    return float(np.percentile(v, q))


def checkpoints(args, tmp: Path, backend) -> dict:
    out = {}
    for kind in MODEL_KINDS:
        trained = Path(args.run) / kind / "best.pt" if args.run else None
        if trained is not None and trained.is_file():
            out[kind] = trained
        elif not args.run or kind != "vgg19":
            out[kind] = untrained_checkpoint(kind, tmp, backend.frame_shape, backend.view)
    return out


def measure(args, backend, drivers, threads, torch_threads):
    loops = {("expert", torch_threads): lambda: ExpertDriver(mix="100,0,0", seed=args.seed)}
    loops.update({key: (lambda key=key: drivers[key]) for key in drivers})
    fps, fwd, act = {k: [] for k in loops}, {k: [] for k in drivers}, {k: [] for k in drivers}
    obs = backend.reset(seed=args.seed)
    reps = {"pilotnet": args.reps, "efficientnet_lite0": max(10, args.reps // 3), "vgg19": max(10, args.reps // 10)}
    for r in range(args.rounds):
        for key in (list(loops) if r % 2 == 0 else list(loops)[::-1]):
            steps = args.steps if key[0] != "vgg19" else max(30, args.steps // 3)
            fps[key].append(loop_fps(backend, loops[key](), steps, args.seed))
        for key in (list(drivers) if r % 2 == 0 else list(drivers)[::-1]):
            torch.set_num_threads(key[1])
            fwd[key] += forward_ms(drivers[key], obs.frame, reps[key[0]])
            drivers[key].use_threads()
            act[key] += act_ms(drivers[key], obs, reps[key[0]])
        print(f"  round {r + 1}: " + ", ".join(f"{k}/{n} {fps[(k, n)][-1]:.1f} FPS" for k, n in loops), flush=True)
    return {k: statistics.median(v) for k, v in fps.items()}, fwd, act


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", help="a run folder with <kind>/best.pt (default: untrained models)")
    ap.add_argument("--steps", type=int, default=150, help="loop steps per run (15 per simulated second)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=100, help="PilotNet latency samples per round (fewer for the others)")
    ap.add_argument("--vehicles", type=int, default=20, help="traffic (laptop and paper presets: 20)")
    ap.add_argument("--view", default="dashcam", choices=["dashcam", "heading", "world"])
    ap.add_argument("--seed", type=int, default=EVAL_SEED_BASE)
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="e2e-bench-drive-"))
    backend = HighwayBackend(scenario={"vehicles_count": args.vehicles, "duration": 10_000}, view=args.view)
    torch_threads = torch.get_num_threads()
    threads = sorted({1, torch_threads})
    ckpts = checkpoints(args, tmp, backend)
    drivers = {(k, n): ModelDriver(c, device="cpu", cpu_threads=n) for k, c in ckpts.items() for n in threads}
    print(f"torch {torch.__version__}, CPU, threads {threads} | course scenario, {args.view} view, {args.vehicles} "
          f"vehicles, {args.steps} steps per loop run, {args.rounds} rounds | models: "
          + ", ".join(f"{display_name(k)} ({'trained' if args.run and (Path(args.run) / k).is_dir() else 'untrained'})"
                      for k in ckpts))
    f, fwd, act = measure(args, backend, drivers, threads, torch_threads)
    ref = f[("expert", torch_threads)]
    print("\nclosed loop (run_episode, on_failure=reset), median over rounds")
    print("| driver | threads | loop FPS | x expert | ms / step |\n|---|---:|---:|---:|---:|")
    for (k, n), v in f.items():
        print(f"| {display_name(k)} | {n} | {v:.1f} | {v / ref:.2f} | {1000 / v:.1f} |")
    print("\nmodel latency at batch 1 (ms), all rounds pooled")
    print("| model | threads | forward p50 | forward p95 | act p50 | act p95 | samples |\n|---|---:|---:|---:|---:|---:|---:|")
    for key in drivers:
        print(f"| {display_name(key[0])} | {key[1]} | {pct(fwd[key], 50):.2f} | {pct(fwd[key], 95):.2f} "
              f"| {pct(act[key], 50):.2f} | {pct(act[key], 95):.2f} | {len(fwd[key])} |")
    print("act = ModelDriver.act: crop, resize, colour, normalisation, forward, gain and cap")
    for k in ckpts:
        best = max(f[(k, n)] for n in threads)
        print(f"{display_name(k)}: best loop FPS {best:.1f}; target >= 30 {'met' if best >= 30 else 'NOT met'}")
    backend.close()
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
