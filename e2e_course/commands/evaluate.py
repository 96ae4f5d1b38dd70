"""``e2e-course evaluate``: closed-loop metrics for a checkpoint or a baseline driver, on one
scenario or on the benchmark's levels (notebook 04)."""
from __future__ import annotations

from ..sim.scenarios import EVAL_SEED_BASE, known_levels
from .common import (
    EPISODES,
    LOCKSTEP_BATCH,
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
                   help=f"the benchmark: a suite or a comma list of levels ({known_levels()}); "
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
    p.add_argument("--batch", type=LOCKSTEP_BATCH, default=None, metavar="K",
                   help="episodes each worker drives side by side, one batched forward for all K each step "
                        "(default: chosen from the model's measured cost, at most 8)")
    p.add_argument("--device", default=None, help="for the model: auto (default), cpu, cuda")
    p.add_argument("--json", required=True, metavar="OUT", help="where to write the metrics")
    add_progress(p)


def make_driver(args):
    from ..evaluation.benchmark import make_driver as from_spec
    return from_spec(driver_spec(args))


def driver_spec(args) -> dict:
    from ..evaluation.benchmark import CONSTANT, EXPERT, model_spec
    if args.checkpoint:
        spec = model_spec(args.checkpoint, args.gain, args.throttle_cap)
    else:
        spec = EXPERT if args.driver == "expert" else {**CONSTANT, "throttle": args.constant_throttle}
    return {**spec, "batch": args.batch} if args.batch is not None else spec


def summary_line(name: str, m: dict) -> str:
    from ..evaluation.stats import intervals_of
    s = intervals_of(m, name)
    return (f"{name:18s} episodes {m['episodes']:3d} | median time to failure {s['median_time_to_failure_s']} | "
            f"autonomy {s['autonomy_percent']} | collisions {m['collisions']:3d} departures {m['lane_departures']:3d}"
            f" | |lat| {m['mean_abs_lateral_offset_m']:.2f} m | {m['fps']:5.1f} FPS")


def eval_config(args, seconds=None):
    """The evaluation the options ask for (``seconds``: a scenario file's duration, which
    ``--duration`` overrides; else the preset's)."""
    from ..evaluation.metrics import EvalConfig
    return EvalConfig.from_preset(args.preset, episodes=args.episodes, seconds=args.duration or seconds,
                                  seed=args.seed, levels=args.suite, gain=args.gain, cap=args.throttle_cap,
                                  view=args.view, workers=args.workers, batch=args.batch,
                                  progress=not args.no_progress)


def run(args) -> int:
    from pathlib import Path

    from ..evaluation.metrics import finite_json
    from ..files import atomic_write_json
    from ..drive.lockstep import check_count
    check_count(args.batch, "--batch")
    check_count(args.workers, "--workers")
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    result = run_suite(args) if args.suite else run_scenario(args)
    atomic_write_json(out, finite_json(result))
    print(f"metrics written to {out}")
    return 0


def run_suite(args) -> dict:
    from ..evaluation.benchmark import run_suite as suite
    if args.scenario_config:
        raise SystemExit("e2e-course evaluate: error: --suite runs the levels' own scenarios; "
                         "leave out --scenario-config (or evaluate one scenario without --suite)")
    name = _name(args)
    result = suite({name: driver_spec(args)}, eval_config(args))
    for level, res in result["levels"].items():
        print(f"{level:9s} " + summary_line(name, res["drivers"][name]))
    return result


def run_scenario(args) -> dict:
    import json

    from ..drive.backends import make_backend
    from ..drive.lockstep import auto_batch
    from ..evaluation.metrics import evaluate, load_scenario_config
    from ..presets import get_preset
    scenario = {"vehicles_count": get_preset(args.preset).vehicles_count,
                **load_scenario_config(args.scenario_config)}
    config = eval_config(args, scenario.pop("duration", None) if not args.duration else None)
    driver = make_driver(args)
    backends = [make_backend("highway", scenario={**scenario, "duration": config.seconds + 5}, view=config.view)]
    batch = config.batch or auto_batch(driver, backends[0].frame_shape, config.episodes)
    backends += [make_backend("highway", scenario={**scenario, "duration": config.seconds + 5}, view=config.view)
                 for _ in range(min(batch, config.episodes) - 1)]
    try:
        metrics = evaluate(driver, backends, config)
    finally:
        for backend in backends:
            backend.close()
    name = _name(args)
    print(summary_line(name, metrics))
    level = "scenario " + json.dumps(scenario, sort_keys=True)
    return {"drivers": {name: metrics}, "level": level,
            "settings": {"preset": config.preset, "episodes": config.episodes, "seed": config.seed,
                         "duration_s": config.seconds, "scenario": scenario, "view": config.view,
                         "checkpoint": args.checkpoint, "steering_gain": config.gain, "throttle_cap": config.cap}}


def _name(args) -> str:
    if args.checkpoint:
        from ..learn.checkpoint import load_checkpoint
        return load_checkpoint(args.checkpoint)["meta"]["model_kind"]
    return args.driver
