"""``e2e-course record-human``: a person drives and is recorded (notebook 05; ``record-pad`` is the old name).

``--backend highway`` (default) opens a window on the course scenario, driven with the
keyboard (default) or a pad: human data without the game. ``--backend gta`` grabs the GTA V
window while the person drives the game with the pad. Same dataset format either way; the
person tags the strategy (keys 1/2/3/0, pad A/X/B) and the manifest says who drove.
"""
from __future__ import annotations

from .common import EPISODES, FPS, MINUTES, SEED, add_region, add_scenario, add_view, frame_size

DRIVERS = ("keyboard", "pad")
DEFAULT_WINDOW = "Grand Theft Auto V"


def capture_target(window: str | None, region) -> dict:
    """The window and region to grab: ``--region`` alone is a screen region, ``--window`` alone
    the window, both a region inside the window; neither: the game's window."""
    if window is None and region is None:
        window = DEFAULT_WINDOW
    return {"window": window, "region": tuple(region) if region else None}


def driver_kind(args) -> str:
    """``--driver``, else the keyboard on highway-env and the pad in the game."""
    from ..errors import CourseError
    kind = args.driver or ("pad" if args.backend == "gta" else "keyboard")
    if kind == "keyboard" and args.backend == "gta":
        raise CourseError("--driver keyboard reads keys from its own window, which the game would cover; "
                          "drive GTA V with --driver pad")
    return kind


def make_driver(kind: str, mapping_path=None):
    """The person's driver (tests replace this to inject scripted keys or a fake pad)."""
    if kind == "keyboard":
        from ..drive.drivers.keyboard import KeyboardDriver
        return KeyboardDriver()
    from ..drive.drivers.gamepad import GamepadDriver
    from ..gta.gamepad import GamepadReader, PadMapping
    mapping = PadMapping.load_or_default(mapping_path) if mapping_path else PadMapping.load_or_default()
    return GamepadDriver(GamepadReader(mapping))


def make_world(args, driver):
    from ..drive.backends import make_backend
    if args.backend == "gta":
        from ..drive.backends.gta import GTAConfig
        config = GTAConfig(fps=args.fps, resize=args.resize, **capture_target(args.window, args.region))
        return make_backend("gta", config=config, human=getattr(driver, "reader", None))
    from ..evaluation.metrics import load_scenario_config
    scenario = load_scenario_config(args.scenario_config)
    if args.minutes:
        scenario = {**scenario, "duration": args.minutes * 60 + 5}
    return make_backend("highway", view=args.view, scenario=scenario or None)


def run(args) -> int:
    from ..record.human import record_human
    kind = driver_kind(args)
    driver = make_driver(kind, args.mapping)
    try:
        backend = make_world(args, driver)
    except BaseException:
        getattr(driver, "close", lambda: None)()
        raise
    seeds = None if args.seed is None else [args.seed + i for i in range(args.episodes)]
    print(_help_line(kind, driver))
    try:
        summaries = record_human(backend, args.out, driver=driver, episodes=args.episodes, seeds=seeds,
                                 duration=args.minutes * 60 if args.minutes else None)
    finally:
        backend.close()
    frames = sum(s.steps for s in summaries)
    print(f"{args.out}: recorded {frames} frames in {len(summaries)} episode(s) "
          f"(`e2e-course dataset-info {args.out}` shows the strategy mix)")
    return 0


def _help_line(kind: str, driver) -> str:
    if kind == "keyboard":
        from ..drive.drivers.keyboard import HELP
        return f"keyboard driving: {HELP} (0 = untagged 'human')"
    m = driver.reader.mapping
    return (f"pad driving ({driver.reader.describe().split(':')[0]}): tags {m.tag_legend()}; pause button "
            f"{m.pause_button}, quit button {m.quit_button}")


def add_arguments(p) -> None:
    p.add_argument("--backend", default="highway", choices=["highway", "gta"],
                   help="highway: the course scenario in a window; gta: grab the GTA V window (default highway)")
    p.add_argument("--driver", choices=DRIVERS, default=None,
                   help="keyboard (arrows/WASD, 1/2/3 tag the strategy) or pad (Xbox pad, A/X/B tag); "
                        "default keyboard on highway, pad on gta")
    p.add_argument("--out", required=True, help="dataset folder (resumed if it exists)")
    p.add_argument("--episodes", type=EPISODES, default=1)
    p.add_argument("--minutes", type=MINUTES, default=None, help="stop each episode after this long")
    p.add_argument("--seed", type=SEED, default=None, help="first episode's scenario seed (highway; default random)")
    p.add_argument("--mapping", default=None, metavar="PATH", help="pad mapping file (default: the saved one)")
    add_view(p)
    add_scenario(p)
    p.add_argument("--window", default=None, help=f"window title to capture (gta; default {DEFAULT_WINDOW!r})")
    add_region(p, "screen region to capture (gta); with --window, a region inside the window")
    p.add_argument("--fps", type=FPS, default=10.0, help="frames per second recorded (gta)")
    p.add_argument("--resize", type=frame_size, metavar="WxH", help="store frames at this size, e.g. 320x180 (gta)")
