"""``e2e-course evaluate``: closed-loop metrics for a checkpoint or a baseline driver, on one
scenario or on the benchmark's levels (notebook 04)."""
from __future__ import annotations

from ..presets import EVAL_SEED_BASE
from .common import (
    EPISODES,
    PROCESSES,
    SECONDS,
    SEED,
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
    p.add_argument("--suite", metavar="LEVELS", default=None,
                   help="the benchmark: a suite (standard) or levels (cruise,traffic,curves,lighting,lag,unseen); "
                        "each level has its own held-out seeds")
    add_preset(p)
    p.add_argument("--episodes", type=EPISODES, default=None, help="held-out episodes (default: the preset's)")
    p.add_argument("--duration", type=SECONDS, default=None, help="simulated seconds per episode (default: the preset's)")
    p.add_argument("--seed", type=SEED, default=EVAL_SEED_BASE,
                   help=f"first episode seed without --suite (default {EVAL_SEED_BASE}: never used for collection)")
    add_scenario(p)
    add_view(p)
    add_inference(p)
    add_constant_throttle(p)
    p.add_argument("--workers", type=PROCESSES, default=1, help="with --suite: worker processes (default 1)")
    p.add_argument("--device", default=None, help="for the model: auto (default), cpu, cuda")
    p.add_argument("--json", required=True, metavar="OUT", help="where to write the metrics")
    add_progress(p)


def make_driver(args):
    from ..evaluation.benchmark import make_driver as from_spec
    return from_spec(driver_spec(args))


def driver_spec(args) -> dict:
    from ..evaluation.benchmark import CONSTANT, EXPERT, model_spec
    if args.checkpoint:
        return model_spec(args.checkpoint, args.gain, args.throttle_cap)
    return EXPERT if args.driver == "expert" else {**CONSTANT, "throttle": args.constant_throttle}


def summary_line(name: str, m: dict) -> str:
    from ..evaluation.stats import summarise
    s = summarise(m)
    return (f"{name:18s} episodes {m['episodes']:3d} | median time to failure {s['median_time_to_failure_s']} | "
            f"autonomy {s['autonomy_percent']} | collisions {m['collisions']:3d} departures {m['lane_departures']:3d}"
            f" | |lat| {m['mean_abs_lateral_offset_m']:.2f} m | {m['fps']:5.1f} FPS")


def run(args) -> int:
    from pathlib import Path

    from ..evaluation.metrics import finite_json
    from ..files import atomic_write_json
    from ..presets import get_preset
    preset = get_preset(args.preset, eval_episodes=args.episodes, eval_seconds=args.duration)
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    result = run_suite(args, preset) if args.suite else run_scenario(args, preset)
    atomic_write_json(out, finite_json(result))
    print(f"metrics written to {out}")
    return 0


def run_suite(args, preset) -> dict:
    from ..evaluation.benchmark import run_suite as suite
    if args.scenario_config:
        raise SystemExit("e2e-course evaluate: error: --suite runs the levels' own scenarios; "
                         "leave out --scenario-config (or evaluate one scenario without --suite)")
    name = _name(args)
    result = suite({name: driver_spec(args)}, args.suite, preset, view=args.view, workers=args.workers,
                   progress=not args.no_progress)
    for level, res in result["levels"].items():
        print(f"{level:9s} " + summary_line(name, res["drivers"][name]))
    return result


def run_scenario(args, preset) -> dict:
    import json

    from ..drive.backends import make_backend
    from ..evaluation.metrics import evaluate, load_scenario_config
    scenario = {"vehicles_count": preset.vehicles_count, **load_scenario_config(args.scenario_config)}
    duration = scenario.pop("duration", None) if not args.duration else None
    duration = args.duration or duration or preset.eval_seconds
    driver = make_driver(args)
    backend = make_backend("highway", scenario={**scenario, "duration": duration + 5}, view=args.view)
    metrics = evaluate(driver, backend, episodes=preset.eval_episodes, seed=args.seed, duration=duration,
                       progress=not args.no_progress)
    name = _name(args)
    print(summary_line(name, metrics))
    level = "scenario " + json.dumps(scenario, sort_keys=True)
    return {"drivers": {name: metrics}, "level": level,
            "settings": {"preset": preset.name, "episodes": preset.eval_episodes, "seed": args.seed,
                         "duration_s": duration, "scenario": scenario, "view": args.view,
                         "checkpoint": args.checkpoint, "steering_gain": args.gain, "throttle_cap": args.throttle_cap}}


def _name(args) -> str:
    if args.checkpoint:
        from ..learn.checkpoint import load_checkpoint
        return load_checkpoint(args.checkpoint)["meta"]["model_kind"]
    return args.driver
