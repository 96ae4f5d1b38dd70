"""``e2e-course gamepad-test``: live axes and buttons of the Xbox pad, calibration, saved mapping (notebook 05)."""
from __future__ import annotations

import sys
import time

from ..gta.gamepad import (
    DEFAULT_PATH,
    GamepadError,
    GamepadReader,
    PadMapping,
    calibrate,
    list_joysticks,
)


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
    say(f"  pause = button {pause}; now press the button for QUIT")
    quit_ = wait_button(reader, sleep)
    if quit_ == pause:
        raise GamepadError(f"pause and quit cannot be the same button ({pause})")
    return PadMapping.from_dict({**mapping.to_dict(), "pause_button": pause, "quit_button": quit_})


def run(args) -> int:
    joysticks = list_joysticks()
    print("controllers:", ", ".join(f"{i}: {n}" for i, n in joysticks) or "none")
    mapping = PadMapping.load_or_default(args.mapping)
    if args.index is not None:
        mapping = PadMapping.from_dict({**mapping.to_dict(), "joystick_index": args.index})
    if args.deadzone is not None:
        mapping = PadMapping.from_dict({**mapping.to_dict(), "deadzone": args.deadzone})
    reader = GamepadReader(mapping, index=args.index)
    print(f"reading {reader.name!r}; quit button {mapping.quit_button} (or Ctrl-C) ends the live view")
    if args.calibrate:
        mapping = run_calibration(reader)
        reader.mapping = mapping
    if args.seconds != 0 or not args.calibrate:
        live(reader, args.seconds)
    if args.save:
        mapping = PadMapping.from_dict({**mapping.to_dict(), "joystick_name": reader.name})
        path = mapping.save(args.save if args.save is not True else DEFAULT_PATH)
        print(f"mapping saved to {path}: {mapping.to_dict()}")
    return 0


def add_arguments(p) -> None:
    p.description = ("Live text view of the pad (SDL joystick API). --calibrate finds the steering and trigger "
                     "axes (SDL drivers number them differently) and the pause/quit buttons; --save writes the "
                     "mapping used by recording and driving.")
    p.add_argument("--seconds", type=float, default=10.0, help="live view length, 0 = until quit (default 10)")
    p.add_argument("--calibrate", action="store_true", help="guided calibration before the live view")
    p.add_argument("--index", type=int, default=None, help="pygame joystick index (default: the saved one or 0)")
    p.add_argument("--deadzone", type=float, default=None, help="stick deadzone 0..1 (default 0.08)")
    p.add_argument("--mapping", default=str(DEFAULT_PATH), help=f"mapping to start from (default {DEFAULT_PATH})")
    p.add_argument("--save", nargs="?", const=True, default=None, metavar="PATH",
                   help=f"save the mapping (default path {DEFAULT_PATH})")
