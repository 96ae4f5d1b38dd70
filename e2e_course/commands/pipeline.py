"""``e2e-course pipeline``: the whole course in one command (the README's main job)."""


def run(args) -> int:
    from ..pipeline import run_pipeline
    run_pipeline(args.out or f"runs/{args.preset or 'pipeline'}", preset=args.preset, seed=args.seed,
                 weights=args.weights, allow_random_init=args.allow_random_init, gain=args.gain,
                 throttle_cap=args.throttle_cap, progress=not args.no_progress)
    return 0


def register(sub) -> None:
    p = sub.add_parser("pipeline", help="collect, train PilotNet and VGG-19, evaluate, write a report")
    p.add_argument("--preset", default=None, help="quick | laptop | paper (default $E2E_COURSE_PRESET or laptop)")
    p.add_argument("--out", default=None, help="run folder (default runs/PRESET); running again resumes it")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--weights", metavar="PATH", help="VGG-19 ImageNet weights file")
    p.add_argument("--allow-random-init", action="store_true",
                   help="train VGG-19 with random frozen convs when ImageNet weights are missing (loudly noted)")
    p.add_argument("--gain", type=float, default=1.5)
    p.add_argument("--throttle-cap", type=float, default=0.6)
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)
