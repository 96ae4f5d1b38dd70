"""Render time of the dashcam frame next to highway-env's own top-down frame, for the course env.

Both draw the same states of the course env (same config, same seed): each round advances the
simulation one step, then times, interleaved, ``--frames`` dashcam renders
(``DashcamRenderer.render``, the recorded 200 x 88 frame; again with the label map) and as
many of highway-env's ``env.render()`` (its top-down rgb_array frame). Everything runs on one
thread (OpenCV and BLAS pinned to one). The table gives medians over the rounds of ms per
frame, by the wall clock and by this thread's CPU time (which a busy machine inflates less),
the frames per second and the ratio to highway-env's render.

Run: python bench/render.py [--frames N] [--rounds R] [--seed S]
"""
from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse
import platform
import statistics
import tempfile
import time

import cv2
import numpy as np


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def make_course_env(seed: int):
    """The course env with highway-env's rgb_array rendering, through gymnasium when the
    scenario module registers it, else built directly (the same simulator)."""
    if not os.environ.get("XDG_RUNTIME_DIR"):        # silences SDL's warning on a headless machine
        os.environ["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="bench-render-xdg-")
    from e2e_course.sim import road as scenario
    if hasattr(scenario, "register") and hasattr(scenario, "ENV_ID"):
        import gymnasium as gym
        scenario.register()
        env = gym.make(scenario.ENV_ID, render_mode="rgb_array", config={"start_station": 1200.0})
    else:
        env = scenario.CourseHighwayEnv(config={"start_station": 1200.0}, render_mode="rgb_array")
    env.reset(seed=seed)
    return env


def timed(fn, frames: int) -> tuple[float, float]:
    """(wall, cpu) seconds per call of fn over ``frames`` calls."""
    wall, cpu = time.perf_counter(), time.thread_time()
    for _ in range(frames):
        fn()
    return (time.perf_counter() - wall) / frames, (time.thread_time() - cpu) / frames


def run(frames: int, rounds: int, seed: int) -> dict:
    from e2e_course.sim.dashcam import DashcamRenderer
    env = make_course_env(seed)
    sim = env.unwrapped
    dashcam = DashcamRenderer(seed=seed)
    env.render()                                             # open highway-env's viewer untimed
    dashcam.render(sim.road, sim.vehicle)
    modes = {
        "dashcam": lambda: dashcam.render(sim.road, sim.vehicle),
        "dashcam + labels": lambda: dashcam.render(sim.road, sim.vehicle, labels=True),
        "highway-env render()": env.render,
    }
    times = {name: ([], []) for name in modes}
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(rounds):
        env.step(action)
        for name, fn in modes.items():
            wall, cpu = timed(fn, frames)
            times[name][0].append(wall)
            times[name][1].append(cpu)
    top_down = env.render()
    if top_down.max() == 0:
        raise SystemExit("highway-env rendered a black frame (is SDL_VIDEODRIVER=dummy set?): its time would be wrong")
    shapes = {"dashcam": dashcam.render(sim.road, sim.vehicle).shape, "highway-env render()": top_down.shape}
    env.close()
    return {"times": times, "shapes": shapes, "vehicles": len(sim.road.vehicles) - 1}


def report(result: dict, frames: int, rounds: int) -> str:
    times, shapes = result["times"], result["shapes"]
    base = statistics.median(times["highway-env render()"][0])
    top_down = shapes["highway-env render()"]
    lines = [
        (f"CPU: {cpu_model()} ({os.cpu_count()} logical cores; one thread used); "
         f"OpenCV {cv2.__version__}, numpy {np.__version__}"),
        (f"{rounds} rounds x {frames} frames per mode, interleaved; {result['vehicles']} traffic vehicles; "
         f"dashcam frame {shapes['dashcam'][1]}x{shapes['dashcam'][0]}, "
         f"highway-env frame {top_down[1]}x{top_down[0]}"),
        "",
        (f"{'mode':<22} {'ms/frame (wall)':>16} {'FPS (wall)':>11} {'ms/frame (CPU)':>15} {'FPS (CPU)':>10} "
         f"{'vs highway-env':>15}"),
    ]
    for name, (wall, cpu) in times.items():
        w, c = statistics.median(wall), statistics.median(cpu)
        lines.append(f"{name:<22} {w * 1e3:>16.3f} {1 / w:>11.0f} {c * 1e3:>15.3f} {1 / c:>10.0f} "
                     f"{base / w:>14.1f}x")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=20, help="frames per mode and round (default 20)")
    parser.add_argument("--rounds", type=int, default=25, help="interleaved rounds (default 25)")
    parser.add_argument("--seed", type=int, default=0, help="env and colour seed (default 0)")
    args = parser.parse_args(argv)
    if args.frames < 1 or args.rounds < 1:
        parser.error("--frames and --rounds must be >= 1")
    cv2.setNumThreads(1)
    print(report(run(args.frames, args.rounds, args.seed), args.frames, args.rounds))


if __name__ == "__main__":
    main()
