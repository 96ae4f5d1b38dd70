"""``e2e-course evaluate``: closed-loop metrics for a checkpoint or a baseline driver (notebook 04)."""
from __future__ import annotations

from ..drivers import ConstantDriver
from ..drivers.model import ModelMismatchError
from ..evaluate import EVAL_SEED_BASE, ScenarioConfigError

USER_ERRORS = (ScenarioConfigError, ModelMismatchError)


def make_driver(args):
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
    from ..backends import make_backend
    from ..evaluate import evaluate, finite_json, load_scenario_config
    from ..recorder import atomic_write_json
    from pathlib import Path
    scenario = load_scenario_config(args.scenario_config)
    duration = args.duration or scenario.pop("duration", None) or 60.0
    out = Path(args.json)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True)
    driver = make_driver(args)
    backend = make_backend("highway", scenario={**scenario, "duration": duration + 5})
    metrics = evaluate(driver, backend, episodes=args.episodes, seed=args.seed, duration=duration,
                       progress=not args.no_progress)
    name = getattr(driver, "kind", None) or driver.name
    result = {"drivers": {name: metrics},
              "settings": {"episodes": args.episodes, "seed": args.seed, "duration_s": duration,
                           "scenario": scenario, "checkpoint": args.checkpoint, "steering_gain": args.gain,
                           "throttle_cap": args.throttle_cap}}
    atomic_write_json(out, finite_json(result))
    print(summary_line(name, metrics))
    print(f"metrics written to {out}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="drive held-out episodes and write closed-loop metrics as JSON")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--checkpoint", metavar="CKPT", help="a trained model (best.pt)")
    who.add_argument("--driver", choices=["expert", "constant"], help="a baseline instead of a model")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=EVAL_SEED_BASE,
                   help=f"first episode seed (default {EVAL_SEED_BASE}: never used for collection)")
    p.add_argument("--duration", type=float, default=None, help="seconds per episode (default 60)")
    p.add_argument("--scenario-config", metavar="JSON", help="scenario overrides: a JSON file or inline object, "
                   'e.g. \'{"lanes_count": 3, "vehicles_count": 30, "curves": false}\'')
    p.add_argument("--gain", type=float, default=1.5, help="steering gain (paper 1.5)")
    p.add_argument("--throttle-cap", type=float, default=0.6, help="throttle cap as a fraction (paper 0.6)")
    p.add_argument("--constant-throttle", type=float, default=ConstantDriver().controls.throttle,
                   help="throttle of the constant baseline (default: holds about 25 m/s)")
    p.add_argument("--device", default=None)
    p.add_argument("--json", required=True, metavar="OUT", help="where to write the metrics")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)
