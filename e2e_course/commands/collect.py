"""``e2e-course collect``: record an expert dataset (notebook 01)."""
from ..drivers.expert import MixError
from ..presets import PRESETS

USER_ERRORS = (MixError,)


def run(args) -> int:
    from ..backends import BACKENDS, BackendError
    from ..collect import collect
    if args.backend != "highway":
        raise BackendError(f"collect drives the scripted expert, which needs the highway backend; "
                           f"for {args.backend!r} record a person with the gamepad driver (notebook 05)"
                           if args.backend in BACKENDS else
                           f"unknown backend {args.backend!r}; expected one of {', '.join(BACKENDS)}")
    r = collect(args.out, frames=args.frames, seed=args.seed, mix=args.mix, preset=args.preset,
                label_mode=args.labels, view=args.view, progress=not args.no_progress)
    print(f"{r.out}: {r.frames} frames ({r.new_frames} new) in {r.episodes} episodes; "
          f"per strategy {r.per_strategy}; collisions {r.collisions}, lane departures {r.lane_departures}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("collect", help="record frames and controls from the scripted expert")
    p.add_argument("--backend", default="highway", help="highway (default)")
    p.add_argument("--frames", type=int, default=None, help="total frames wanted in --out (default: preset)")
    p.add_argument("--out", required=True, help="dataset folder (resumed if it exists)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed")
    p.add_argument("--mix", default="45,20,35", help="lane_center,recovery,braking percentages (sum 100)")
    p.add_argument("--preset", default=None, choices=None, help=f"one of {', '.join(PRESETS)} (default $E2E_COURSE_PRESET or laptop)")
    p.add_argument("--labels", default="corrective", choices=["corrective", "executed"],
                   help="steering label during intended drifts")
    p.add_argument("--view", default="heading", choices=["heading", "world"], help="camera orientation")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)
