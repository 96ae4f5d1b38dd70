"""``e2e-course record-human``: a person drives and is recorded (notebook 05; ``record-pad`` is the old name).

``--backend gta`` grabs the GTA V window; ``--backend highway`` opens a window on the course
scenario, so human data can be recorded without the game. Same dataset format either way.
"""
from __future__ import annotations

from .common import add_view


def _size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
        return w, h
    except ValueError:
        raise SystemExit(f"e2e-course record-human: error: --resize wants WIDTHxHEIGHT, got {text!r}") from None


def run(args) -> int:
    from ..backends import make_backend
    from ..record_human import record_human
    if args.backend == "gta":
        backend = make_backend("gta", window=args.window, region=args.region, fps=args.fps,
                               resize=_size(args.resize) if args.resize else None)
    else:
        backend = make_backend(args.backend, view=args.view)
    try:
        summaries = record_human(backend, args.out, episodes=args.episodes,
                                 duration=args.minutes * 60 if args.minutes else None)
    finally:
        backend.close()
    frames = sum(s.steps for s in summaries)
    print(f"{args.out}: recorded {frames} frames in {len(summaries)} episode(s)")
    return 0


def add_arguments(p) -> None:
    p.add_argument("--backend", default="gta", choices=["gta", "highway"])
    p.add_argument("--out", required=True, help="dataset folder (resumed if it exists)")
    p.add_argument("--window", default="Grand Theft Auto V", help="window title to capture (gta)")
    p.add_argument("--region", type=int, nargs=4, metavar=("LEFT", "TOP", "WIDTH", "HEIGHT"),
                   help="explicit screen region instead of --window")
    p.add_argument("--fps", type=float, default=10.0, help="frames per second recorded (gta)")
    p.add_argument("--resize", metavar="WxH", help="store frames at this size, e.g. 320x180 (gta)")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--minutes", type=float, default=None, help="stop each episode after this long")
    add_view(p)
