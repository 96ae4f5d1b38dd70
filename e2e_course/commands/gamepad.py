"""``e2e-course gamepad-test``: live axes and buttons of the Xbox pad, calibration, saved mapping (notebook 05).

It says first which mapping reads the pad: SDL's GameController mapping (named sticks,
triggers and buttons, the same on every OS) where SDL knows the pad, else the joystick axis
table of this OS or the saved calibration."""
from __future__ import annotations

import sys
import time

from ..gta.gamepad import (
    DEFAULT_PATH,
    TAG_STRATEGIES,
    GamepadError,
    GamepadReader,
    PadMapping,
    button_name,
    calibrate,
    list_joysticks,
)
from .common import DEADZONE, JOYSTICK_INDEX, LIVE_SECONDS


def format_state(state) -> str:
    axes = " ".join(f"{i}:{v:+.2f}" for i, v in enumerate(state.axes))
    down = ",".join(str(i) for i, b in enumerate(state.buttons) if b) or "-"
    c = state.controls
    return f"axes {axes} | buttons down {down} | steering {c.steering:+6.1f} throttle {c.throttle:+5.1f}"


def live(reader: GamepadReader, seconds: float, rate: float = 20.0, out=None, sleep=time.sleep) -> int:
    """Show the pad for ``seconds`` (0 = until the quit button); returns the number of samples."""
    out = out or sys.stdout
    tty = getattr(out, "isatty", lambda: False)()
    n, t_end = 0, time.monotonic() + seconds
    every = 1 if tty else max(1, int(rate / 2))          # a log gets 2 lines per second
    while seconds == 0 or time.monotonic() < t_end:
        state = reader.poll()
        if n % every == 0:
            out.write(("\r" + format_state(state) + "   ") if tty else format_state(state) + "\n")
            out.flush()
        n += 1
        if reader.was_pressed(state, "quit"):
            break
        sleep(1.0 / rate)
    if tty:
        out.write("\n")
    return n


def wait_button(reader: GamepadReader, sleep=time.sleep, timeout: float = 30.0) -> int:
    """Index of the next button pressed."""
    t_end = time.monotonic() + timeout
    reader.poll()
    while time.monotonic() < t_end:
        state = reader.poll()
        if state.pressed:
            return min(state.pressed)
        sleep(0.02)
    raise GamepadError(f"no button pressed within {timeout:g} s")


def run_calibration(reader: GamepadReader, confirm=input, sleep=time.sleep, say=print) -> PadMapping:
    """Guided calibration: four held positions (confirmed with Enter) and two buttons."""
    snaps = {}
    steps = [("stick_right", "Push the LEFT stick fully RIGHT and hold it"),
             ("right_trigger", "Hold the RIGHT trigger (throttle) fully pressed"),
             ("left_trigger", "Hold the LEFT trigger (brake) fully pressed"),
             ("rest", "Release everything (sticks centred, triggers out)")]
    for key, text in steps:
        confirm(f"{text}, then press Enter ")
        reader.poll()
        snaps[key] = reader.poll().axes
    base = PadMapping.from_dict({**reader.mapping.to_dict(), "joystick_name": reader.name})
    mapping = calibrate(snaps["rest"], snaps["stick_right"], snaps["right_trigger"], snaps["left_trigger"], base)
    say("Press the pad button for PAUSE/RESUME (and hand-back)")
    pause = wait_button(reader, sleep)
    say(f"  pause = {button_name(pause)}; now press the button for QUIT")
    quit_ = wait_button(reader, sleep)
    if quit_ == pause:
        raise GamepadError(f"pause and quit cannot be the same button ({button_name(pause)})")
    say(f"  quit = {button_name(quit_)}")
    tags = {}
    for strategy in TAG_STRATEGIES:
        say(f"Press the button that tags frames {strategy.upper()} (the game sees it too: pick one it leaves free)")
        tags[strategy] = wait_button(reader, sleep)
        say(f"  {strategy} = {button_name(tags[strategy])}")
    # PadMapping refuses a button given two jobs, naming both settings
    return PadMapping.from_dict({**mapping.to_dict(), "pause_button": pause, "quit_button": quit_,
                                 "tag_buttons": tags, "api": reader.api}, source="calibration")


def run(args) -> int:
    joysticks = list_joysticks()
    print("controllers:", ", ".join(f"{i}: {n}" for i, n in joysticks) or "none")
    mapping = PadMapping.load_or_default(args.mapping)
    if args.index is not None:
        mapping = PadMapping.from_dict({**mapping.to_dict(), "joystick_index": args.index})
    if args.deadzone is not None:
        mapping = PadMapping.from_dict({**mapping.to_dict(), "deadzone": args.deadzone})
    if args.api is not None:
        mapping = PadMapping.from_dict({**mapping.to_dict(), "api": args.api})
    reader = GamepadReader(mapping, index=args.index)
    print(f"reading {reader.name!r} with the {reader.describe()}")
    print(f"quit button {reader.mapping.quit_button} (or Ctrl-C) ends the live view")
    if args.calibrate:
        mapping = run_calibration(reader)
        reader.mapping = mapping
    if args.seconds != 0 or not args.calibrate:
        live(reader, args.seconds)
    if args.save:
        # a calibration holds the axes as read (its api says which reading); otherwise keep the file's own
        base = reader.mapping if args.calibrate else mapping
        mapping = PadMapping.from_dict({**base.to_dict(), "joystick_name": reader.name})
        path = mapping.save(args.save if args.save is not True else DEFAULT_PATH)
        print(f"mapping saved to {path}: {mapping.to_dict()}")
    return 0


def add_arguments(p) -> None:
    p.description = ("Live text view of the pad, saying which mapping reads it: SDL's GameController mapping "
                     "(named sticks and buttons, the same on every OS) where SDL knows the pad, else SDL's numbered "
                     "joystick axes. --calibrate finds the steering and trigger axes (drivers number them "
                     "differently), the pause/quit buttons and the strategy-tag buttons; --save writes the mapping "
                     "used by recording and driving.")
    p.add_argument("--seconds", type=LIVE_SECONDS, default=10.0, help="live view length, 0 = until quit (default 10)")
    p.add_argument("--calibrate", action="store_true", help="guided calibration before the live view")
    p.add_argument("--index", type=JOYSTICK_INDEX, default=None, help="pygame joystick index (default: the saved one or 0)")
    p.add_argument("--deadzone", type=DEADZONE, default=None, help="stick deadzone 0..1 (default 0.08)")
    p.add_argument("--api", choices=["auto", "controller", "joystick"], default=None,
                   help="auto (default): SDL GameController where SDL knows the pad, else joystick axes")
    p.add_argument("--mapping", default=str(DEFAULT_PATH), help=f"mapping to start from (default {DEFAULT_PATH})")
    p.add_argument("--save", nargs="?", const=True, default=None, metavar="PATH",
                   help=f"save the mapping (default path {DEFAULT_PATH})")
