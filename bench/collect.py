"""Collection speed, side by side in one run (notebook 00 quotes it).

    nice python bench/collect.py [--steps 900] [--rounds 3] [--vehicles 20] [--view dashcam] [--workers 2]

Every row drives the same drive: the scripted expert's first ``--steps`` steps (900: one
laptop-preset episode, 60 s on the curved course) from one seed, found once before timing.
Its mix is lane centre and recovery only, because the braking strategy adds cars, which a
replay of the actions cannot repeat; so every row steps through the same states (checked:
the ego ends where the expert's drive ended).

1. bare: highway-env stepping alone, replaying the drive's simulator actions (for the top-down
   views also its pygame render, which those frames are made from; the dashcam does not need it);
2. backend: ``HighwayBackend.step`` = the same plus driving status and the camera frame
   (the dashcam renderer, or the top-down rotation and resize), replaying the drive's controls;
3. expert: the closed loop, ``run_episode`` with the expert, nothing written;
4. recorded: the same plus a ``DatasetRecorder`` writing to a temp folder (flush every second,
   fsync, compaction at the end, all timed: the recorder's last write is waited for);
The reset is not timed. Rounds alternate the rows (order reversed every other round) so that a
busy machine affects each alike; the table shows medians of wall-clock and of CPU-time rates.
Target: recorded >= 0.9 x bare.

Then whole ``collect`` runs of ``--frames`` frames (the laptop conditions, resets and episode ends
included) with one process and with ``--workers`` (default: collect's default, one per core up to 4),
alternating, against bare highway-env stepping in as many processes at once on the same cores:
recording with workers as a ratio to one process and to bare stepping. Target: workers >= 1.5x one
process on 2 cores.
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import shutil
import statistics
import tempfile
import time
import warnings
from pathlib import Path

from e2e_course.controls import Controls
from e2e_course.data.dataset import open_dataset
from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.loop import Observer, run_episode
from e2e_course.presets import default_workers
from e2e_course.record.collect import collect
from e2e_course.record.config import CollectConfig
from e2e_course.record.recorder import DatasetRecorder

PAPER_FRAMES = 85_000
CONSTANT = Controls(0.0, 20.0)


class Clock:
    """Wall and CPU seconds (CPU time of this process: less sensitive to other jobs on the machine)."""

    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu


MIX = {"lane_center": 60.0, "recovery": 40.0, "braking": 0.0}


def expert(seed: int) -> ExpertDriver:
    return ExpertDriver(mix=MIX, seed=seed)


class Drive:
    """The expert's first ``steps`` steps from ``seed``: its controls, the simulator actions they
    became, and where the ego ended (found once, untimed; every row repeats it)."""

    def __init__(self, backend: HighwayBackend, steps: int, seed: int):
        self.steps, self.seed, self.controls, self.actions = steps, seed, [], []
        sim, step = backend.task.sim, backend.task.sim.step
        sim.step = lambda action: (self.actions.append(action), step(action))[1]
        try:
            run_episode(backend, expert(seed), [ControlsLog(self.controls)], seed=seed, max_steps=steps,
                        on_failure="ignore")
        finally:
            del sim.step
        self.end = backend.task.sim.vehicle.position.copy()

    def check(self, backend: HighwayBackend, what: str) -> None:
        """The row drove the drive: its ego ended where the expert's did."""
        gap = float(((backend.task.sim.vehicle.position - self.end) ** 2).sum() ** 0.5)
        if gap > 1e-6:
            raise SystemExit(f"{what}: the replay left the drive (ended {gap:.2f} m from it); the rows would "
                             "not compare the same states")


class ControlsLog(Observer):
    """Notes the controls the driver sent each step."""

    def __init__(self, out: list):
        self.out = out

    def step(self, obs, decision, next_obs):
        self.out.append(decision.controls)


def bare(backend: HighwayBackend, drive: Drive, render: bool | None = None) -> tuple[float, float]:
    """highway-env stepping alone, replaying the drive's actions; ``render``: also its own pygame
    top-down render (default: only for the top-down views, whose frames are made from it)."""
    sim = backend.task.sim
    backend.reset(seed=drive.seed)
    render = backend.view != "dashcam" if render is None else render
    with Clock() as c:
        for action in drive.actions:
            sim.step(action)
            if render:
                sim.render()
    drive.check(backend, "bare")
    return drive.steps / c.wall, drive.steps / c.cpu


def bare_rendered(backend: HighwayBackend, drive: Drive) -> tuple[float, float]:
    return bare(backend, drive, render=True)


def with_camera(backend: HighwayBackend, drive: Drive) -> tuple[float, float]:
    backend.reset(seed=drive.seed)
    with Clock() as c:
        for controls in drive.controls:
            backend.step(controls)
    drive.check(backend, "backend")
    return drive.steps / c.wall, drive.steps / c.cpu


class EpisodeClock(Observer):
    """Wall and CPU seconds from the episode's first step to its end (the reset left out, as in
    ``bare``)."""

    def episode_start(self, summary, obs):
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def episode_end(self, summary):
        self.wall, self.cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu


def expert_loop(backend: HighwayBackend, drive: Drive) -> tuple[float, float]:
    """The closed loop with the expert and no recorder: separates driving from writing."""
    c = EpisodeClock()
    run_episode(backend, expert(drive.seed), [c], seed=drive.seed, max_steps=drive.steps, on_failure="ignore")
    drive.check(backend, "expert")
    return drive.steps / c.wall, drive.steps / c.cpu


def recorded(backend: HighwayBackend, drive: Drive) -> tuple[float, float, int, int]:
    """(frames/s wall, frames/s CPU, frames, bytes on disk); timed: the episode and the
    recorder's last write (``close``)."""
    out = Path(tempfile.mkdtemp(prefix="e2e-bench-collect-"))
    try:
        rec = DatasetRecorder(out / "ds", backend.frame_shape, backend.name, backend.fps)
        c = EpisodeClock()   # after the recorder, so its episode-end compaction is timed too
        run_episode(backend, expert(drive.seed), [rec, c], seed=drive.seed, max_steps=drive.steps,
                    on_failure="ignore")
        with Clock() as tail:
            rec.close()
        c.wall, c.cpu = c.wall + tail.wall, c.cpu + tail.cpu
        drive.check(backend, "recorded")
        n = rec.frames_recorded
        frames = len(open_dataset(out / "ds"))
        size = sum(p.stat().st_size for p in (out / "ds").rglob("*") if p.is_file())
        return n / c.wall, n / c.cpu, frames, size
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=900, help="steps per run (15 per simulated second)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--vehicles", type=int, default=20, help="traffic (the laptop and paper presets use 20)")
    ap.add_argument("--view", default="dashcam", choices=["dashcam", "heading", "world"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=default_workers(),
                    help="workers of the whole-collect comparison (default: collect's, one per core up to 4)")
    ap.add_argument("--frames", type=int, default=1500, help="frames per collect() in the collect comparison")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", message=".*share an object.*")   # gymnasium's checker, about info dicts

    scenario = {"vehicles_count": args.vehicles, "initial_lane_id": 1}
    backend = HighwayBackend(scenario=scenario, view=args.view)
    drive = Drive(backend, args.steps, args.seed)
    modes = {"bare": bare, "backend": with_camera, "expert": expert_loop, "recorded": recorded}
    backends = dict.fromkeys(modes, backend)
    if args.view == "dashcam":
        modes["rendered"], backends["rendered"] = bare_rendered, backend
    wall = {k: [] for k in modes}
    cpu = {k: [] for k in modes}
    sizes = []
    print(f"course scenario, {args.vehicles} vehicles, view={args.view}, the expert's first {args.steps} steps "
          f"from seed {args.seed} in every run, {args.rounds} rounds alternating {', '.join(modes)}")
    for r in range(args.rounds):
        order = list(modes) if r % 2 == 0 else list(modes)[::-1]
        for k in order:
            result = modes[k](backends[k], drive)
            wall[k].append(result[0])
            cpu[k].append(result[1])
            if k == "recorded":
                sizes.append(result[3] / result[2])
        print(f"  round {r + 1}: " + ", ".join(f"{k} {wall[k][-1]:.1f}/s" for k in modes), flush=True)
    for b in set(backends.values()):
        b.close()

    w = {k: statistics.median(v) for k, v in wall.items()}
    c = {k: statistics.median(v) for k, v in cpu.items()}
    per_frame = statistics.median(sizes)
    h, wd, ch = backend.frame_shape
    print()
    print("medians; wall = steps / elapsed s, CPU = steps / CPU s of this process")
    print(f"| {'what':48s} | {'wall /s':>8s} | {'x bare':>6s} | {'CPU /s':>8s} | {'x bare':>6s} |")
    print(f"| {'-' * 48} | {'-' * 7}: | {'-' * 5}: | {'-' * 7}: | {'-' * 5}: |")
    rows = [("bare highway-env: step" + (" + render" if args.view != "dashcam" else ""), "bare"),
            (f"backend: + status + {args.view} frame", "backend"),
            ("loop: + expert (run_episode, nothing written)", "expert"),
            ("recorded in place: + DatasetRecorder to disk", "recorded")]
    if "rendered" in modes:
        rows.append(("bare highway-env: step + its top-down render", "rendered"))
    for label, k in rows:
        print(f"| {label:48s} | {w[k]:8.1f} | {w[k] / w['bare']:6.2f} | {c[k]:8.1f} | {c[k] / c['bare']:6.2f} |")
    print()
    ratio = w["recorded"] / w["bare"]
    print(f"recorded in one process / bare (wall) = {ratio:.2f}, (CPU) = {c['recorded'] / c['bare']:.2f}")
    if "rendered" in modes:
        print(f"recorded dashcam / bare highway-env with its own render (the cheapest way it makes any frame): "
              f"wall {w['recorded'] / w['rendered']:.2f}, CPU {c['recorded'] / c['rendered']:.2f}")
    print(f"bytes per frame on disk: {per_frame:,.0f} (frame {h}x{wd}x{ch} = {h * wd * ch:,} bytes + labels, "
          "metadata, .npy headers, manifest)")
    print(f"projected {PAPER_FRAMES:,} frames: {per_frame * PAPER_FRAMES / 1e9:.2f} GB on disk")
    compare_workers(args, drive, scenario)


def bare_in_process(scenario: dict, view: str, steps: int, seed: int, barrier, results) -> None:
    """One process's bare stepping of the drive, started with the others at ``barrier``."""
    backend = HighwayBackend(scenario=scenario, view=view)
    drive = Drive(backend, steps, seed)
    barrier.wait()
    results.put(bare(backend, drive)[0])
    backend.close()


def bare_on_cores(n: int, scenario: dict, args) -> float:
    """Steps/s of ``n`` processes stepping highway-env bare at once (the same drive each), summed."""
    ctx = multiprocessing.get_context("spawn")
    barrier, results = ctx.Barrier(n), ctx.Queue()
    procs = [ctx.Process(target=bare_in_process, args=(scenario, args.view, args.steps, args.seed, barrier, results))
             for _ in range(n)]
    for p in procs:
        p.start()
    total = sum(results.get() for _ in procs)
    for p in procs:
        p.join()
    return total


def compare_workers(args, drive: Drive, scenario: dict) -> None:
    """Whole collect() runs with 1 and with N processes, alternating (medians of 2 rounds), against
    bare stepping in 1 and N processes at once."""
    n = args.workers
    rates = {1: [], n: []}
    for r in range(2):
        for k in ((1, n) if r % 2 == 0 else (n, 1)):
            out = Path(tempfile.mkdtemp(prefix="e2e-bench-workers-")) / "ds"
            config = CollectConfig.from_preset("laptop", frames=args.frames, workers=k, view=args.view,
                                               scenario={"vehicles_count": args.vehicles}, progress=False)
            with Clock() as c:
                collect(out, config)
            shutil.rmtree(out.parent, ignore_errors=True)
            rates[k].append(args.frames / c.wall)
    one, many = statistics.median(rates[1]), statistics.median(rates[n])
    bare_one, bare_many = bare_on_cores(1, scenario, args), bare_on_cores(n, scenario, args)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print()
    print(f"collect() of {args.frames} frames (laptop conditions, {args.view} view), {cores} cores here; "
          f"bare: highway-env stepping the drive in as many processes at once")
    print(f"| processes | collect frames/s | bare steps/s | collect / bare | x collect with 1 process |\n"
          f"|---:|---:|---:|---:|---:|\n"
          f"| 1 | {one:.1f} | {bare_one:.1f} | {one / bare_one:.2f} | 1.00 |\n"
          f"| {n} | {many:.1f} | {bare_many:.1f} | {many / bare_many:.2f} | {many / one:.2f} |")
    target = "met" if many / one >= 1.5 or n < 2 else "NOT met"
    print(f"collect with {n} workers / one process = {many / one:.2f} (target >= 1.5 on 2 cores: {target}); "
          f"projected paper preset ({PAPER_FRAMES:,} frames) at this rate: about {PAPER_FRAMES / many / 60:.0f} min")


if __name__ == "__main__":
    main()
