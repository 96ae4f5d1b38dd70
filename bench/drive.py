"""Closed-loop inference speed, side by side in one run (issue 5; notebook 04 quotes it).

    nice python bench/drive.py [--checkpoint best.pt] [--steps 150] [--rounds 3] [--reps 200]
    nice python bench/drive.py --checkpoint runs/laptop/pilotnet/best.pt --autonomy [--episodes 10 --duration 90]

1. loop FPS: ``run_episode`` on the course scenario (same seed, same traffic) with the expert
   (render + physics + camera + a cheap driver: the reference), PilotNet and VGG-19 through
   :class:`~e2e_course.drivers.model.ModelDriver` (pre-processing, forward, gain and cap);
2. model latency at batch 1: the forward pass alone on a pre-processed frame, and
   ``ModelDriver.act`` (pre-processing included), p50 / p95.

Both with 1 CPU thread (ModelDriver's default for PilotNet) and with torch's default (2 here,
ModelDriver's default for VGG-19): at batch 1, on a CPU shared with other processes, extra
threads cost PilotNet far more than they save, while VGG-19 uses them. Repetitions are interleaved (order reversed every other round) and the table shows medians.
Without ``--checkpoint`` an untrained PilotNet is saved to a temp checkpoint, the path the
driver takes anyway; VGG-19 always has random conv filters here (no ImageNet weights
offline): speed does not depend on weight values. ``--autonomy`` then drives the given
checkpoint on held-out seeds and prints the evaluation table (laptop figure: >= 98 %
autonomy, median time to first failure >= 60 s on 10 episodes of 90 s).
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

from e2e_course.backends.highway import HighwayBackend
from e2e_course.checkpoint import make_meta, save_checkpoint
from e2e_course.drivers.expert import ExpertDriver
from e2e_course.drivers.model import ModelDriver
from e2e_course.evaluate import EVAL_SEED_BASE, evaluate
from e2e_course.loop import run_episode
from e2e_course.models import build_model
from e2e_course.preprocess import default_config, preprocess
from e2e_course.train import DEFAULT_COLOUR


def untrained_checkpoint(kind: str, folder: Path, frame_shape) -> Path:
    """A freshly initialised model saved like train() saves one (meta from make_meta)."""
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = build_model(kind)
    config = default_config(frame_shape, "highway", colour=DEFAULT_COLOUR[kind])
    meta = make_meta(model, config.to_dict(), "untrained", 0, float("nan"), frame_shape=list(frame_shape),
                     backend="highway", weights_pretrained=False if kind == "vgg19" else None)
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


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", help="a trained PilotNet best.pt (default: an untrained PilotNet)")
    ap.add_argument("--steps", type=int, default=150, help="loop steps per run (15 per simulated second)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=200, help="PilotNet latency samples per round (VGG-19: reps/10)")
    ap.add_argument("--vehicles", type=int, default=20, help="traffic (laptop and paper presets: 20)")
    ap.add_argument("--no-vgg-loop", action="store_true", help="skip VGG-19's (slow) closed-loop FPS")
    ap.add_argument("--default-threads-only", action="store_true",
                    help="only the driver's default thread count (skip the torch-default rows)")
    ap.add_argument("--autonomy", action="store_true", help="also evaluate --checkpoint on held-out seeds")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--duration", type=float, default=90.0)
    ap.add_argument("--seed", type=int, default=EVAL_SEED_BASE)
    args = ap.parse_args(argv)
    if args.autonomy and not args.checkpoint:
        ap.error("--autonomy needs --checkpoint (an untrained model would only measure noise)")
    warnings.filterwarnings("ignore", message=".*share an object.*")

    tmp = Path(tempfile.mkdtemp(prefix="e2e-bench-drive-"))
    backend = HighwayBackend(scenario={"vehicles_count": args.vehicles, "duration": 10_000})
    ckpts = {"pilotnet": args.checkpoint or untrained_checkpoint("pilotnet", tmp, backend.frame_shape),
             "vgg19": untrained_checkpoint("vgg19", tmp, backend.frame_shape)}
    torch_threads = torch.get_num_threads()
    driver_threads = 1           # ModelDriver's default for PilotNet; VGG-19 keeps torch's own
    threads = [driver_threads] + ([torch_threads] if torch_threads != driver_threads else [])
    if args.default_threads_only:
        threads = threads[:1]

    def make(kind, n):
        return ModelDriver(ckpts[kind], device="cpu", cpu_threads=n)
    drivers = {(k, n): make(k, n) for n in threads for k in ckpts}
    if drivers[("pilotnet", driver_threads)].kind != "pilotnet":
        ap.error(f"{args.checkpoint}: is a {drivers[('pilotnet', driver_threads)].kind} checkpoint, expected pilotnet")
    obs = backend.reset(seed=args.seed)
    print(f"torch {torch.__version__}, CPU; torch's default {torch_threads} threads, ModelDriver's default "
          f"{driver_threads} | course scenario, {args.vehicles} vehicles, {args.steps} steps per loop run, "
          f"{args.rounds} rounds | PilotNet: {args.checkpoint or 'untrained'}; VGG-19: random conv filters")

    tname = lambda n: f"{n} (torch)" if n == torch_threads else f"{n}"      # noqa: E731
    loops = {("expert", torch_threads): lambda: ExpertDriver(mix="100,0,0", seed=args.seed)}
    for n in threads:
        loops[("pilotnet", n)] = lambda n=n: drivers[("pilotnet", n)]
        if not args.no_vgg_loop:
            loops[("vgg19", n)] = lambda n=n: drivers[("vgg19", n)]
    lat = list(drivers)
    fps = {k: [] for k in loops}
    fwd = {k: [] for k in lat}
    act = {k: [] for k in lat}
    reps = {"pilotnet": args.reps, "vgg19": max(10, args.reps // 10)}
    vgg_steps = max(30, args.steps // 3)
    for r in range(args.rounds):
        order = list(loops) if r % 2 == 0 else list(loops)[::-1]
        for key in order:
            fps[key].append(loop_fps(backend, loops[key](), vgg_steps if key[0] == "vgg19" else args.steps, args.seed))
        for key in (lat if r % 2 == 0 else lat[::-1]):
            torch.set_num_threads(key[1])
            fwd[key] += forward_ms(drivers[key], obs.frame, reps[key[0]])
            torch.set_num_threads(torch_threads)
            act[key] += act_ms(drivers[key], obs, reps[key[0]])
        print(f"  round {r + 1}: " + ", ".join(f"{k}/{n} {fps[(k, n)][-1]:.1f} FPS" for k, n in loops), flush=True)

    f = {k: statistics.median(v) for k, v in fps.items()}
    ref = f[("expert", torch_threads)]
    print()
    print("closed loop (run_episode, on_failure=reset), median over rounds")
    print(f"| {'driver':36s} | {'threads':>11s} | {'loop FPS':>8s} | {'x expert':>8s} | {'ms / step':>9s} |")
    print(f"| {'-' * 36} | {'-' * 11} | {'-' * 7}: | {'-' * 7}: | {'-' * 8}: |")
    labels = {"expert": "expert (render + physics reference)", "pilotnet": "PilotNet (ModelDriver)",
              "vgg19": "VGG-19 (ModelDriver)"}
    for (k, n) in loops:
        print(f"| {labels[k]:36s} | {tname(n):>11s} | {f[(k, n)]:8.1f} | {f[(k, n)] / ref:8.2f} | {1000 / f[(k, n)]:9.1f} |")
    print()
    print("model latency at batch 1 (ms), all rounds pooled")
    print(f"| {'model':9s} | {'threads':>11s} | {'forward p50':>11s} | {'forward p95':>11s} | {'act p50':>8s} "
          f"| {'act p95':>8s} | {'samples':>7s} |")
    print(f"| {'-' * 9} | {'-' * 11} | {'-' * 10}: | {'-' * 10}: | {'-' * 7}: | {'-' * 7}: | {'-' * 6}: |")
    for key in sorted(lat, key=lambda k: (k[0] != "pilotnet", k[1] != driver_threads)):
        print(f"| {key[0]:9s} | {tname(key[1]):>11s} | {pct(fwd[key], 50):11.2f} | {pct(fwd[key], 95):11.2f} "
              f"| {pct(act[key], 50):8.2f} | {pct(act[key], 95):8.2f} | {len(fwd[key]):7d} |")
    print("act = ModelDriver.act: crop, resize, YUV/ImageNet normalisation, forward, gain and cap")
    p = f[("pilotnet", driver_threads)]
    print(f"\nPilotNet loop FPS {p:.1f} with {driver_threads} thread (its driver default): target >= 30 "
          f"{'met' if p >= 30 else 'NOT met'}; the model costs {100 * (1 - p / ref):.0f} % of the expert loop's rate")
    if ("vgg19", torch_threads) in f:
        print(f"VGG-19 loop FPS {f[('vgg19', torch_threads)]:.1f} with torch's {torch_threads} threads (its driver "
              "default; paper: 5-10 FPS on a mobile RTX 2060 shared with the game)")

    if args.autonomy:
        print(f"\nautonomy: {args.episodes} held-out episodes of {args.duration:g} s from seed {args.seed}")
        ev = HighwayBackend(scenario={"vehicles_count": args.vehicles, "duration": args.duration + 5})
        m = evaluate(drivers[("pilotnet", driver_threads)], ev, episodes=args.episodes, seed=args.seed, duration=args.duration,
                     progress=False)
        ev.close()
        print(f"| {'seed':>6s} | {'TTF (s)':>7s} | {'collisions':>10s} | {'departures':>10s} | {'autonomy %':>10s} |")
        print(f"| {'-' * 5}: | {'-' * 6}: | {'-' * 9}: | {'-' * 9}: | {'-' * 9}: |")
        for e in m["per_episode"]:
            print(f"| {e['seed']:6d} | {e['time_to_failure_s']:7.1f} | {e['collisions']:10d} "
                  f"| {e['lane_departures']:10d} | {e['autonomy_percent']:10.1f} |")
        ok = m["autonomy_percent"] >= 98 and m["median_time_to_failure_s"] >= 60
        print(f"autonomy {m['autonomy_percent']:.1f} %, median TTF {m['median_time_to_failure_s']:.1f} s, "
              f"mean TTF {m['mean_time_to_failure_s']:.1f} s, {m['episodes_without_failure']}/{m['episodes']} clean, "
              f"|lat| {m['mean_abs_lateral_offset_m']:.2f} m, {m['fps']:.0f} FPS; laptop target (>= 98 %, "
              f"median >= 60 s): {'met' if ok else 'NOT met'}")
    backend.close()
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
