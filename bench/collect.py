"""Collection speed, side by side in one run (issue 2; notebook 01 quotes it).

    nice python bench/collect.py [--steps 120] [--rounds 4] [--vehicles 20] [--view heading]

On the course scenario, same config and resolution for all four:

1. bare: highway-env alone, ``env.step`` + ``env.render`` with a constant action (the env the
   backend builds, so the render size and traffic are identical);
2. backend: ``HighwayBackend.step`` = the same plus driving status and our camera
   (rotation about the ego + resize to 232x66), constant controls;
3. expert: the closed loop, ``run_episode`` with the scripted expert, nothing written (its
   braking strategy adds cars ahead, so traffic differs a little from the constant action);
4. recorded: the same plus a ``DatasetRecorder`` writing to a temp folder (flush every second,
   fsync, compaction at the end, all timed). As in 1 and 2, the reset is not timed.

Every run starts from the same seed on the lead-in straight. Rounds alternate the four (order
reversed every other round) so that a noisy machine affects each alike; the table shows medians
of wall-clock and of CPU-time rates. Target: recorded >= 0.9 x bare.
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
import warnings
from pathlib import Path

from e2e_course.backends.highway import HighwayBackend
from e2e_course.controls import Controls
from e2e_course.dataset import open_dataset
from e2e_course.drivers.expert import ExpertDriver
from e2e_course.loop import Observer, run_episode
from e2e_course.recorder import DatasetRecorder

PAPER_FRAMES = 85_000
CONSTANT = Controls(0.0, 20.0)


class Clock:
    """Wall and CPU seconds (CPU time of this process: less sensitive to other jobs on the machine)."""

    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu


def bare(backend: HighwayBackend, steps: int, seed: int) -> tuple[float, float]:
    env = backend.env
    env.reset(seed=seed)
    action = backend.action_for(CONSTANT)
    with Clock() as c:
        for _ in range(steps):
            env.step(action)
            env.render()
    return steps / c.wall, steps / c.cpu


def with_camera(backend: HighwayBackend, steps: int, seed: int) -> tuple[float, float]:
    backend.reset(seed=seed)
    with Clock() as c:
        for _ in range(steps):
            backend.step(CONSTANT)
    return steps / c.wall, steps / c.cpu


class EpisodeClock(Observer):
    """Wall and CPU seconds from the episode's first step to its end (the reset left out, as in
    ``bare``); ``extra`` adds work done after the episode (the recorder's final write)."""

    def episode_start(self, summary, obs):
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def episode_end(self, summary):
        self.wall, self.cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu


def expert_loop(backend: HighwayBackend, steps: int, seed: int) -> tuple[float, float]:
    """The closed loop with the expert and no recorder: separates driving from writing."""
    c = EpisodeClock()
    run_episode(backend, ExpertDriver(seed=seed), [c], seed=seed, max_steps=steps, on_failure="ignore")
    return steps / c.wall, steps / c.cpu


def recorded(backend: HighwayBackend, steps: int, seed: int) -> tuple[float, float, int, int]:
    """(frames/s wall, frames/s CPU, frames, bytes on disk); timed: the episode (its reset
    included) and the final write."""
    out = Path(tempfile.mkdtemp(prefix="e2e-bench-collect-"))
    try:
        rec = DatasetRecorder(out / "ds", backend.frame_shape, backend.name, backend.fps)
        c = EpisodeClock()       # after the recorder, so its episode-end compaction is timed too
        run_episode(backend, ExpertDriver(seed=seed), [rec, c], seed=seed, max_steps=steps, on_failure="ignore")
        with Clock() as tail:
            rec.close()
        c.wall, c.cpu = c.wall + tail.wall, c.cpu + tail.cpu
        n = rec.frames_recorded
        frames = len(open_dataset(out / "ds"))
        size = sum(p.stat().st_size for p in (out / "ds").rglob("*") if p.is_file())
        return n / c.wall, n / c.cpu, frames, size
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300, help="steps per run (15 per simulated second)")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--vehicles", type=int, default=20, help="traffic (the laptop and paper presets use 20)")
    ap.add_argument("--view", default="heading", choices=["heading", "world"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", message=".*share an object.*")   # gymnasium's checker, about info dicts

    # the lead-in straight, lane 1: at 25 m/s the constant action stays on the road for > 20 s
    scenario = {"vehicles_count": args.vehicles, "start_station": 150.0, "initial_lane_id": 1}
    backend = HighwayBackend(scenario=scenario, view=args.view)
    modes = {"bare": bare, "backend": with_camera, "expert": expert_loop, "recorded": recorded}
    wall = {k: [] for k in modes}
    cpu = {k: [] for k in modes}
    sizes = []
    print(f"course scenario, {args.vehicles} vehicles, view={args.view}, {args.steps} steps per run, "
          f"{args.rounds} rounds alternating {', '.join(modes)}")
    for r in range(args.rounds):
        order = list(modes) if r % 2 == 0 else list(modes)[::-1]
        for k in order:
            result = modes[k](backend, args.steps, args.seed)
            wall[k].append(result[0])
            cpu[k].append(result[1])
            if k == "recorded":
                sizes.append(result[3] / result[2])
        print(f"  round {r + 1}: " + ", ".join(f"{k} {wall[k][-1]:.1f}/s" for k in modes), flush=True)
    backend.close()

    w = {k: statistics.median(v) for k, v in wall.items()}
    c = {k: statistics.median(v) for k, v in cpu.items()}
    per_frame = statistics.median(sizes)
    h, wd, ch = backend.frame_shape
    print()
    print("medians; wall = steps / elapsed s, CPU = steps / CPU s of this process")
    print(f"| {'what':46s} | {'wall /s':>8s} | {'x bare':>6s} | {'CPU /s':>8s} | {'x bare':>6s} |")
    print(f"| {'-' * 46} | {'-' * 7}: | {'-' * 5}: | {'-' * 7}: | {'-' * 5}: |")
    rows = [("bare highway-env: env.step + env.render", "bare"),
            ("backend: + status + camera (rotate, resize)", "backend"),
            ("loop: + expert (run_episode, nothing written)", "expert"),
            ("recorded: + DatasetRecorder to disk", "recorded")]
    for label, k in rows:
        print(f"| {label:46s} | {w[k]:8.1f} | {w[k] / w['bare']:6.2f} | {c[k]:8.1f} | {c[k] / c['bare']:6.2f} |")
    ratio = w["recorded"] / w["bare"]
    print()
    print(f"recorded / bare (wall) = {ratio:.2f}, (CPU) = {c['recorded'] / c['bare']:.2f}; "
          f"target >= 0.9: {'met' if ratio >= 0.9 else 'NOT met'}")
    print(f"bytes per frame on disk: {per_frame:,.0f} (frame {h}x{wd}x{ch} = {h * wd * ch:,} bytes + labels, "
          "metadata, .npy headers, manifest)")
    print(f"projected {PAPER_FRAMES:,} frames: {per_frame * PAPER_FRAMES / 1e9:.2f} GB on disk, "
          f"about {PAPER_FRAMES / w['recorded'] / 60:.0f} min to record at {w['recorded']:.0f} frames/s")


if __name__ == "__main__":
    main()
