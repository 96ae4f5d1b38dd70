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
5. (dashcam view) recorded as ``collect(render_process=True)`` records: the frames drawn and the
   recorder writing in a render process while the simulator steps on (``ProcessRecorder``);
   its CPU column counts both processes.

The reset is not timed. Rounds alternate the rows (order reversed every other round) so that a
busy machine affects each alike; the table shows medians of wall-clock and of CPU-time rates.
Target: recorded >= 0.9 x bare.

``--workers N`` then times ``collect`` of the same number of frames with 1 and with N simulator
processes (same run, alternating), and projects the paper preset's 85,000 frames on 8 cores.
``--collect-render-process`` times a whole laptop ``collect`` (its three conditions, resets and
episode ends included) of ``--frames`` frames recorded in place and in a render process, alternating.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
import warnings
from pathlib import Path

from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.controls import Controls
from e2e_course.data.dataset import open_dataset
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.loop import Observer, run_episode
from e2e_course.record.recorder import DatasetRecorder
from e2e_course.record.recorder_process import ProcessRecorder

PAPER_FRAMES = 85_000
CONSTANT = Controls(0.0, 20.0)


def cpu_seconds(pids=()) -> float:
    """CPU seconds of this process plus those of ``pids`` (render processes; read from /proc)."""
    total = time.process_time()
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def render_pids(backend) -> list[int]:
    view = backend.task.view
    return [view.process.process.pid] if hasattr(view, "process") else []


class Clock:
    """Wall and CPU seconds (CPU time of this process, and of ``pids``: less sensitive to other
    jobs on the machine)."""

    def __init__(self, pids=()):
        self.pids = pids

    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), cpu_seconds(self.pids)
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.wall, cpu_seconds(self.pids) - self.cpu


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
    ``bare``); ``extra`` adds work done after the episode (the recorder's final write)."""

    def __init__(self, pids=()):
        self.pids = pids

    def episode_start(self, summary, obs):
        self.wall, self.cpu = time.perf_counter(), cpu_seconds(self.pids)

    def episode_end(self, summary):
        self.wall, self.cpu = time.perf_counter() - self.wall, cpu_seconds(self.pids) - self.cpu


def expert_loop(backend: HighwayBackend, drive: Drive) -> tuple[float, float]:
    """The closed loop with the expert and no recorder: separates driving from writing."""
    c = EpisodeClock()
    run_episode(backend, expert(drive.seed), [c], seed=drive.seed, max_steps=drive.steps, on_failure="ignore")
    drive.check(backend, "expert")
    return drive.steps / c.wall, drive.steps / c.cpu


def recorded(backend: HighwayBackend, drive: Drive, recorder=DatasetRecorder) -> tuple[float, float, int, int]:
    """(frames/s wall, frames/s CPU, frames, bytes on disk); timed: the episode and the
    recorder's last write (``close``)."""
    out = Path(tempfile.mkdtemp(prefix="e2e-bench-collect-"))
    try:
        rec = recorder(out / "ds", backend.frame_shape, backend.name, backend.fps)
        pids = render_pids(backend)
        c = EpisodeClock(pids)   # after the recorder, so its episode-end compaction is timed too
        run_episode(backend, expert(drive.seed), [rec, c], seed=drive.seed, max_steps=drive.steps,
                    on_failure="ignore")
        with Clock(pids) as tail:
            rec.close()
        c.wall, c.cpu = c.wall + tail.wall, c.cpu + tail.cpu
        drive.check(backend, recorder.__name__)
        n = rec.frames_recorded
        frames = len(open_dataset(out / "ds"))
        size = sum(p.stat().st_size for p in (out / "ds").rglob("*") if p.is_file())
        return n / c.wall, n / c.cpu, frames, size
    finally:
        shutil.rmtree(out, ignore_errors=True)


def recorded_in_render_process(backend: HighwayBackend, drive: Drive) -> tuple[float, float, int, int]:
    """``recorded`` as ``collect(render_process=True)`` does it: frames drawn and written there."""
    return recorded(backend, drive, ProcessRecorder)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=900, help="steps per run (15 per simulated second)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--vehicles", type=int, default=20, help="traffic (the laptop and paper presets use 20)")
    ap.add_argument("--view", default="dashcam", choices=["dashcam", "heading", "world"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=0, help="also compare collect() with 1 and N processes")
    ap.add_argument("--frames", type=int, default=1500, help="frames per collect() in the collect comparisons")
    ap.add_argument("--collect-render-process", action="store_true",
                    help="also compare whole collect() runs with and without the render process")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", message=".*share an object.*")   # gymnasium's checker, about info dicts

    scenario = {"vehicles_count": args.vehicles, "initial_lane_id": 1}
    backend = HighwayBackend(scenario=scenario, view=args.view)
    drive = Drive(backend, args.steps, args.seed)
    modes = {"bare": bare, "backend": with_camera, "expert": expert_loop, "recorded": recorded}
    backends = dict.fromkeys(modes, backend)
    if args.view == "dashcam":
        modes["rendered"], backends["rendered"] = bare_rendered, backend
        modes["pipelined"] = recorded_in_render_process
        backends["pipelined"] = HighwayBackend(scenario=scenario, view=args.view, render="process")
        modes["pipelined"](backends["pipelined"], Drive(backend, 20, args.seed))   # start the render process, untimed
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
        rows.insert(4, ("recorded as collect does: in a render process", "pipelined"))
        rows.append(("bare highway-env: step + its top-down render", "rendered"))
    for label, k in rows:
        print(f"| {label:48s} | {w[k]:8.1f} | {w[k] / w['bare']:6.2f} | {c[k]:8.1f} | {c[k] / c['bare']:6.2f} |")
    print()
    names = {"recorded": "recorded in place", "pipelined": "recorded in a render process (collect's default)"}
    for k in ("recorded", "pipelined") if "pipelined" in modes else ("recorded",):
        ratio = w[k] / w["bare"]
        print(f"{names[k]} / bare (wall) = {ratio:.2f}, (CPU) = {c[k] / c['bare']:.2f}; "
              f"target >= 0.9: {'met' if ratio >= 0.9 else 'NOT met'}")
    if "rendered" in modes:
        print(f"recorded dashcam / bare highway-env with its own render (the cheapest way it makes any frame): "
              f"wall {w['recorded'] / w['rendered']:.2f}, CPU {c['recorded'] / c['rendered']:.2f}")
    print(f"bytes per frame on disk: {per_frame:,.0f} (frame {h}x{wd}x{ch} = {h * wd * ch:,} bytes + labels, "
          "metadata, .npy headers, manifest)")
    best = "pipelined" if "pipelined" in w else "recorded"
    print(f"projected {PAPER_FRAMES:,} frames: {per_frame * PAPER_FRAMES / 1e9:.2f} GB on disk, "
          f"about {PAPER_FRAMES / w[best] / 60:.0f} min to record at {w[best]:.0f} frames/s")
    if args.workers > 1:
        compare_workers(args)
    if args.collect_render_process:
        compare_render_process(args)


def compare_workers(args) -> None:
    """collect() of the same frames with 1 and with N processes, alternating, medians of 2 rounds."""

    from e2e_course.record.collect import collect
    rates = {1: [], args.workers: []}
    for r in range(2):
        for n in ((1, args.workers) if r % 2 == 0 else (args.workers, 1)):
            out = Path(tempfile.mkdtemp(prefix="e2e-bench-workers-")) / "ds"
            with Clock() as c:
                collect(out, frames=args.frames, workers=n, preset="laptop", view=args.view, progress=False,
                        scenario={"vehicles_count": args.vehicles})
            shutil.rmtree(out.parent, ignore_errors=True)
            rates[n].append(args.frames / c.wall)
    one, many = statistics.median(rates[1]), statistics.median(rates[args.workers])
    cores = os.cpu_count() or 1
    print()
    print(f"collect() of {args.frames} frames ({args.view} view), {cores} cores here:")
    print(f"| processes | frames/s | x 1 process |\n|---:|---:|---:|\n| 1 | {one:.1f} | 1.00 |\n"
          f"| {args.workers} | {many:.1f} | {many / one:.2f} |")
    per_core = many / min(args.workers, cores)
    print(f"projected paper preset ({PAPER_FRAMES:,} frames) on 8 cores at {per_core:.0f} frames/s per process: "
          f"about {PAPER_FRAMES / (8 * per_core) / 60:.0f} min (1 process: {PAPER_FRAMES / one / 60:.0f} min)")


def compare_render_process(args) -> None:
    """Whole laptop collect() runs, frames drawn in place against in a render process, 2 rounds alternating."""
    from e2e_course.record.collect import collect
    rates = {False: [], True: []}
    for r in range(2):
        for mode in ((False, True) if r % 2 == 0 else (True, False)):
            out = Path(tempfile.mkdtemp(prefix="e2e-bench-render-process-")) / "ds"
            with Clock() as c:
                collect(out, frames=args.frames, preset="laptop", view="dashcam", progress=False, render_process=mode)
            shutil.rmtree(out.parent, ignore_errors=True)
            rates[mode].append(args.frames / c.wall)
    inline, process = statistics.median(rates[False]), statistics.median(rates[True])
    print()
    print(f"collect() of {args.frames} frames, laptop conditions, one simulator process:")
    print(f"| frames drawn and written | frames/s | x in place |\n|---|---:|---:|\n| in place | {inline:.1f} | 1.00 |\n"
          f"| in a render process (collect's default) | {process:.1f} | {process / inline:.2f} |")


if __name__ == "__main__":
    main()
