"""``e2e-course drive``: one closed-loop episode with a trained model, optionally saved as a video
(notebook 04; ``--backend gta``: notebook 05)."""
from __future__ import annotations

from .common import add_inference, add_preset, add_scenario, add_view


def add_arguments(p) -> None:
    p.add_argument("--checkpoint", required=True, metavar="CKPT")
    p.add_argument("--backend", default="highway", choices=["highway", "gta"])
    add_preset(p)
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the preset's)")
    p.add_argument("--seed", type=int, default=None, help="episode seed (default: the first held-out seed)")
    p.add_argument("--video", metavar="OUT", help="out.gif or out.mp4")
    add_scenario(p)
    add_view(p)
    add_inference(p)
    p.add_argument("--window", default="Grand Theft Auto V", help="window title to capture (gta)")
    p.add_argument("--fps", type=float, default=10.0, help="control rate in the game (gta)")


def run(args) -> int:
    from ..backends import make_backend
    from ..drivers.model import ModelDriver
    from ..evaluate import load_scenario_config
    from ..presets import get_preset
    preset = get_preset(args.preset)
    args.duration = args.duration or preset.eval_seconds
    scenario = {"vehicles_count": preset.vehicles_count, **load_scenario_config(args.scenario_config)}
    driver = ModelDriver(args.checkpoint, steering_gain=args.gain, throttle_cap=args.throttle_cap)
    if args.backend == "gta":       # the game: the virtual pad drives, the person supervises on the real pad
        from ..gta.gamepad import GamepadReader
        backend = make_backend("gta", window=args.window, vpad="auto", human=GamepadReader(), fps=args.fps)
    else:
        backend = make_backend("highway", scenario={**scenario, "duration": args.duration + 5}, view=args.view)
    try:
        return _drive(args, driver, backend)
    finally:
        backend.close()


def _drive(args, driver, backend) -> int:
    from ..evaluate import TraceObserver, episode_metrics
    from ..loop import run_episode
    from ..presets import EVAL_SEED_BASE
    from ..video import VideoObserver, save_video
    observers = [TraceObserver()]
    if args.video:
        inset = backend.topdown if getattr(backend, "view", None) == "dashcam" else None
        observers.append(VideoObserver(stride=1, scale=3 if inset else 2, title=f"{driver.kind} drives", inset=inset))
    summary = run_episode(backend, driver, observers, seed=args.seed if args.seed is not None else EVAL_SEED_BASE,
                          duration=args.duration, on_failure="reset")
    m = episode_metrics(summary, observers[0].arrays())
    print(f"{driver.kind}: drove {m.duration_s:.0f} s, {m.distance_m:.0f} m; first failure at "
          f"{m.time_to_failure_s:.1f} s; collisions {m.collisions}, lane departures {m.lane_departures}; "
          f"autonomy {m.autonomy_percent:.1f} %; {m.fps:.0f} FPS")
    if args.video:
        path = save_video(observers[1].frames, args.video, fps=backend.fps)
        print(f"video written to {path}")
    return 0
