"""``e2e-course evaluate``: closed-loop metrics for a checkpoint or a baseline driver (notebook 04)."""
from __future__ import annotations

from ..presets import EVAL_SEED_BASE
from .common import (
    add_constant_throttle,
    add_inference,
    add_preset,
    add_progress,
    add_scenario,
    add_view,
)


def add_arguments(p) -> None:
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--checkpoint", metavar="CKPT", help="a trained model (best.pt)")
    who.add_argument("--driver", choices=["expert", "constant"], help="a baseline instead of a model")
    add_preset(p)
    p.add_argument("--episodes", type=int, default=None, help="held-out episodes (default: the preset's)")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds per episode (default: the preset's)")
    p.add_argument("--seed", type=int, default=EVAL_SEED_BASE,
                   help=f"first episode seed (default {EVAL_SEED_BASE}: never used for collection)")
    add_scenario(p)
    add_view(p)
    add_inference(p)
    add_constant_throttle(p)
    p.add_argument("--device", default=None, help="for the model: auto (default), cpu, cuda")
    p.add_argument("--json", required=True, metavar="OUT", help="where to write the metrics")
    add_progress(p)


def make_driver(args):
    from ..drivers import ConstantDriver
    from ..drivers.expert import ExpertDriver
    from ..drivers.model import ModelDriver
    if args.checkpoint:
        return ModelDriver(args.checkpoint, steering_gain=args.gain, throttle_cap=args.throttle_cap,
                           device=args.device)
    if args.driver == "expert":
        return ExpertDriver(mix="100,0,0", seed=args.seed)
    return ConstantDriver(0.0, args.constant_throttle)


def summary_line(name: str, m: dict) -> str:
    return (f"{name:10s} episodes {m['episodes']:3d} | time to failure mean {m['mean_time_to_failure_s']:6.1f} s "
            f"median {m['median_time_to_failure_s']:6.1f} s | autonomy {m['autonomy_percent']:5.1f} % | "
            f"collisions {m['collisions']:3d} departures {m['lane_departures']:3d} | "
            f"|lat| {m['mean_abs_lateral_offset_m']:.2f} m | {m['fps']:5.1f} FPS | "
            f"latency p50 {m['model_latency_ms_p50']:.2f} ms")


def run(args) -> int:
    from pathlib import Path

    from ..backends import make_backend
    from ..evaluate import evaluate, finite_json, load_scenario_config
    from ..files import atomic_write_json
    from ..presets import get_preset
    preset = get_preset(args.preset)
    scenario = {"vehicles_count": preset.vehicles_count, **load_scenario_config(args.scenario_config)}
    duration = args.duration or scenario.pop("duration", None) or preset.eval_seconds
    episodes = args.episodes or preset.eval_episodes
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    driver = make_driver(args)
    backend = make_backend("highway", scenario={**scenario, "duration": duration + 5}, view=args.view)
    metrics = evaluate(driver, backend, episodes=episodes, seed=args.seed, duration=duration,
                       progress=not args.no_progress)
    name = getattr(driver, "kind", None) or driver.name
    result = {"drivers": {name: metrics},
              "settings": {"preset": preset.name, "episodes": episodes, "seed": args.seed, "duration_s": duration,
                           "scenario": scenario, "view": args.view, "checkpoint": args.checkpoint,
                           "steering_gain": args.gain, "throttle_cap": args.throttle_cap}}
    atomic_write_json(out, finite_json(result))
    print(summary_line(name, metrics))
    print(f"metrics written to {out}")
    return 0
