"""``e2e-course drive``: one closed-loop episode with a trained model, optionally saved as a video
(notebook 04; ``--backend gta`` and ``--record-takeovers``: notebook 05)."""
from __future__ import annotations

from ..sim.scenarios import TAKEOVER_SEED_BASE
from .common import FPS, SECONDS, SEED, add_inference, add_preset, add_region, add_scenario, add_view, frame_size

SUPERVISORS = ("expert", "keyboard", "pad")
# Takeover recordings are training data: their seeds stay clear of collection (0, 1, ...) and
# of evaluation (EVAL_SEED_BASE, 10000 on).


def add_arguments(p) -> None:
    p.add_argument("--checkpoint", required=True, metavar="CKPT")
    p.add_argument("--backend", default="highway", choices=["highway", "gta"])
    add_preset(p)
    p.add_argument("--duration", type=SECONDS, default=None, help="simulated seconds (default: the preset's)")
    p.add_argument("--seed", type=SEED, default=None,
                   help="episode seed (default: the first held-out seed; with --record-takeovers "
                        f"{TAKEOVER_SEED_BASE} + the episode number)")
    p.add_argument("--video", metavar="OUT", help="out.gif or out.mp4")
    add_scenario(p)
    add_view(p)
    add_inference(p)
    add_saliency_arguments(p)
    add_gta_arguments(p)
    add_takeover_arguments(p)


def run(args) -> int:
    from ..drive.drivers.model import ModelDriver
    from ..evaluation.metrics import load_scenario_config
    from ..presets import get_preset
    preset = get_preset(args.preset)
    args.duration = args.duration or preset.eval_seconds
    scenario = {"vehicles_count": preset.vehicles_count, **load_scenario_config(args.scenario_config)}
    driver = ModelDriver(args.checkpoint, steering_gain=args.gain, throttle_cap=args.throttle_cap)
    person, rule = make_supervisor(args) if (args.record_takeovers or args.supervisor) else (None, None)
    try:
        backend = open_backend(args, driver, scenario, person)
    except BaseException:
        getattr(person, "close", lambda: None)()
        raise
    if person is not None:
        from ..drive.drivers.supervised import SupervisedDriver
        driver = SupervisedDriver(driver, person, rule)
    try:
        return _drive(args, driver, backend)
    finally:
        getattr(driver, "close", lambda: None)()
        backend.close()


def open_backend(args, driver, scenario: dict, person=None):
    from ..drive.backends import make_backend
    if args.backend == "gta":
        return gta_backend(args, driver.meta, person)
    return make_backend("highway", scenario={**scenario, "duration": args.duration + 5}, view=args.view)


def _drive(args, driver, backend) -> int:
    from ..evaluation.metrics import TraceObserver, episode_metrics
    from ..drive.loop import run_episode
    from ..sim.scenarios import EVAL_SEED_BASE
    from ..drive.video import VideoObserver, save_video
    observers = [TraceObserver()]
    saliency = saliency_overlay(args, driver)
    if args.video:
        inset = backend.topdown if getattr(backend, "view", None) == "dashcam" else None
        observers.append(VideoObserver(stride=1, scale=3 if inset else 2, title=f"{driver.kind} drives", inset=inset,
                                       saliency=saliency))
    takeovers = takeover_recorder(args, backend, driver)
    episode, seed = 0, args.seed if args.seed is not None else EVAL_SEED_BASE
    if takeovers is not None:
        episode = takeovers.next_episode
        seed = args.seed if args.seed is not None else TAKEOVER_SEED_BASE + episode
        observers.append(takeovers)
    try:
        summary = run_episode(backend, driver, observers, seed=seed, episode=episode, duration=args.duration,
                              on_failure="reset")
    finally:
        if takeovers is not None:
            takeovers.close()
    m = episode_metrics(summary, observers[0].arrays())
    print(f"{driver.kind}: drove {m.duration_s:.0f} s, {m.distance_m:.0f} m; first failure at "
          f"{m.time_to_failure_s:.1f} s; collisions {m.collisions}, lane departures {m.lane_departures}; "
          f"autonomy {m.autonomy_percent:.1f} %; {m.fps:.0f} FPS")
    report_takeovers(args, driver, takeovers)
    if args.video:
        path = save_video(observers[1].frames, args.video, fps=backend.fps)
        print(f"video written to {path}")
    return 0


# -- why it steers: the saliency map drawn live (notebook 06) -------------------------------------
def add_saliency_arguments(p) -> None:
    p.add_argument("--saliency", metavar="METHOD", default=None,
                   help="with --video: draw the model's saliency map over each frame, live: vbp (VisualBackProp, "
                        "a forward pass, no gradient), gradcam (Grad-CAM of the steering) or occlusion (slow)")


def saliency_overlay(args, driver):
    """For ``--saliency``: the callable ``VideoObserver`` draws each frame with (None without it)."""
    method = getattr(args, "saliency", None)
    if method is None:
        return None
    from ..errors import CourseError
    from ..explain.maps import Explainer, check_method
    check_method(method, "--saliency")
    if not args.video:
        raise CourseError("--saliency draws the map on the video: add --video out.gif (or out.mp4)")
    model_driver = driver if hasattr(driver, "config") else driver.model     # a supervised driver wraps it
    return Explainer.from_driver(model_driver, method)


# -- the game: grab it as the model learned it ---------------------------------------------------
def add_gta_arguments(p) -> None:
    p.add_argument("--window", default=None,
                   help="window title to capture (gta; default: the training recording's, else 'Grand Theft Auto V')")
    add_region(p, "screen region to capture (gta; with --window: inside the window); default: the "
                  "training recording's")
    p.add_argument("--resize", type=frame_size, metavar="WxH",
                   help="resize grabs to this (gta; default: the training frames' size)")
    p.add_argument("--fps", type=FPS, default=None,
                   help="control rate in the game (gta; default: the recording's, else 10)")


def gta_capture_options(meta: dict, args) -> dict:
    """``window``, ``region``, ``resize``, ``fps`` for the game: what the command line gives, else
    what the training recording stored (the checkpoint's ``capture``), so the model sees frames
    grabbed and resized as it learned; without a recorded size, the trained frame size."""
    from .record_human import capture_target
    rec = meta.get("capture") or {}
    if args.window is not None or args.region is not None:
        target = capture_target(args.window, args.region)
    else:
        target = capture_target(rec.get("window"), rec.get("region"))
    shape = meta.get("frame_shape")
    resize = (args.resize or (tuple(rec["resize"]) if rec.get("resize") else None)
              or ((int(shape[1]), int(shape[0])) if shape else None))
    fps = args.fps or rec.get("fps") or 10.0
    return {**target, "resize": resize, "fps": float(fps)}


def capture_size_note(meta: dict, backend) -> str | None:
    """A warning when the grab is not the size the model's training recording grabbed."""
    size = (meta.get("capture") or {}).get("size")
    h, w = backend.capture.frame_shape[:2]
    if not size or [w, h] == list(size):
        return None
    smaller = w < size[0] or h < size[1]
    out = backend.frame_shape
    return (f"note: the game grab is {w}x{h}, {'smaller than' if smaller else 'not'} the {size[0]}x{size[1]} "
            f"the model was trained on; frames are resized to {out[1]}x{out[0]}, but the game shows another field "
            f"of view at another size: set the game window to {size[0]}x{size[1]}, or pass --region")


def gta_backend(args, meta: dict, person=None, settings: dict | None = None, **parts):
    """The game at the learned size; a person's pad supervises (in the backend, or, with
    ``person``, through the supervised driver that records the takeovers). ``settings``: more
    :class:`~e2e_course.drive.backends.gta.GTAConfig` fields; ``parts``: the backend's ``capture``,
    ``vpad``, ``human`` or ``hooks`` instead of the real ones (tests)."""
    from ..drive.backends import make_backend
    from ..drive.backends.gta import GTAConfig
    config = GTAConfig(**gta_capture_options(meta, args), supervise=person is None, **(settings or {}))
    reader = parts.pop("human", None) or getattr(person, "reader", None)
    if reader is None:
        from ..gta.gamepad import GamepadReader
        reader = GamepadReader()
    backend = make_backend("gta", config=config, vpad=parts.pop("vpad", "auto"), human=reader, **parts)
    note = capture_size_note(meta, backend)
    if note:
        print(note)
    return backend


# -- people take over: human-gated DAgger -------------------------------------------------------
def add_takeover_arguments(p) -> None:
    p.add_argument("--record-takeovers", metavar="DIR", default=None,
                   help="record the frames and controls of every takeover, tagged 'takeover', into this dataset "
                        "folder (new, or the model's training dataset to append to)")
    p.add_argument("--supervisor", choices=SUPERVISORS, default=None,
                   help="who takes over: pad (input past a 30%% dead zone; default in gta), keyboard (any driving "
                        "key; default on highway) or expert (highway: beyond 1 m from the lane centre or under "
                        "2.5 s to collision, hands back when centred and steady); letting go for 1 s hands back")


def make_supervisor(args):
    """``(person driver, takeover rule)`` for ``--supervisor``."""
    from ..drive.drivers.supervised import ExpertTakeover, InputTakeover
    from ..errors import CourseError
    kind = args.supervisor or ("pad" if args.backend == "gta" else "keyboard")
    if kind in ("expert", "keyboard") and args.backend == "gta":
        raise CourseError(f"--supervisor {kind} cannot watch the game: in GTA V a person supervises with the pad "
                          "(--supervisor pad)")
    if kind == "expert":
        from ..drive.drivers.expert import ExpertDriver
        return ExpertDriver(mix="100,0,0", seed=args.seed), ExpertTakeover()
    if kind == "keyboard":
        from ..drive.drivers.keyboard import KeyboardDriver
        return KeyboardDriver(), InputTakeover()
    from ..drive.drivers.gamepad import GamepadDriver
    return GamepadDriver(), InputTakeover()


def takeover_recorder(args, backend, driver):
    if not args.record_takeovers:
        return None
    from ..record.human import TakeoverRecorder
    settings = {"supervisor": args.supervisor or ("pad" if args.backend == "gta" else "keyboard"),
                "rule": driver.rule.describe(), "checkpoint": str(args.checkpoint)}
    return TakeoverRecorder(args.record_takeovers, backend, settings)


def report_takeovers(args, driver, takeovers) -> None:
    if not hasattr(driver, "takeovers"):
        return
    line = f"takeovers: {driver.takeovers} ({driver.takeover_steps} steps driven by the {driver.person.name})"
    if takeovers is not None:
        line += (f"; {takeovers.frames} frames recorded into {args.record_takeovers} (tagged 'takeover'; "
                 f"retrain with `e2e-course train --data TRAINING_DATA --data {args.record_takeovers}`)")
    print(line)
