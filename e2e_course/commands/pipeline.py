"""``e2e-course pipeline``: the whole course in one command (the README's main job)."""
from __future__ import annotations

import argparse

from ..presets import Fig9Scope
from ..sim.scenarios import known_levels
from .common import PROCESSES, ROUNDS, SEED, add_inference, add_preset, add_progress, add_view


def add_arguments(p) -> None:
    add_preset(p)
    p.add_argument("--out", default=None, help="run folder (default runs/PRESET); running again resumes it")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--weights", metavar="PATH", help="VGG-19 ImageNet weights file (default: torchvision's cache)")
    p.add_argument("--allow-random-init", action="store_true",
                   help="train VGG-19 with random frozen convs when ImageNet weights are missing (loudly noted)")
    p.add_argument("--suite", default=None, metavar="LEVELS",
                   help=f"benchmark levels: a suite or a comma list such as cruise,lag ({known_levels()}; "
                        "default: the preset's, quick for quick and standard otherwise)")
    p.add_argument("--workers", type=PROCESSES, default=None,
                   help="evaluation worker processes (default: one per CPU core, at most 4)")
    p.add_argument("--iterations", type=ROUNDS, default=0, metavar="K",
                   help=f"then K rounds of improving the data, the paper's Fig. 9 ({ROUNDS.describe()}; default 0)")
    p.add_argument("--ways", type=ways, default=",".join(Fig9Scope().ways),
                   help="how rounds improve the data: mix (the paper's strategy re-tuning), dagger, or both (default)")
    p.add_argument("--iteration-levels", type=iteration_levels, default=Fig9Scope().levels,
                   help=f"levels each round is scored on (a suite name or a comma list; default {Fig9Scope().levels})")
    p.add_argument("--rounds-from-scratch", action="store_true",
                   help="train every round from fresh weights for every epoch (default: from the last round's "
                        "weights for half the epochs); kept in a folder of its own")
    add_view(p)
    add_inference(p)
    add_progress(p)


def run(args) -> int:
    from ..experiments.pipeline import PipelineConfig, run_pipeline
    from ..presets import get_preset
    preset = get_preset(args.preset)
    config = PipelineConfig(preset=preset, seed=args.seed, weights=args.weights, allow_random_init=args.allow_random_init,
                            gain=args.gain, cap=args.throttle_cap, levels=args.suite, view=args.view,
                            workers=args.workers, iterations=args.iterations, ways=args.ways,
                            iteration_levels=args.iteration_levels, warm_start=not args.rounds_from_scratch,
                            progress=not args.no_progress)
    run_pipeline(args.out or f"runs/{preset.name}", config)
    return 0


def ways(text: str) -> tuple:
    """An argparse ``type=``: ``--ways`` checked while the command line is parsed, before any work."""
    from ..experiments.iterations import IterationError, check_ways
    try:
        return check_ways(text)
    except IterationError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--ways: ")) from None


def iteration_levels(text: str) -> str:
    """An argparse ``type=``: ``--iteration-levels`` checked while the command line is parsed."""
    from ..experiments.iterations import IterationError, check_levels
    try:
        return check_levels(text)
    except IterationError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--iteration-levels: ")) from None
