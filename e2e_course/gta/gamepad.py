"""Reading an Xbox pad through pygame's joystick API (notebook 05).

Steering is the left stick's X axis, mapped to -100..100 after a deadzone; throttle is
right trigger minus left trigger, mapped to -60..60 (negative = brake), as in the paper.
SDL drivers number the axes differently: on Windows (XInput) the triggers are usually
separate axes 4 (LT) and 5 (RT), on Linux (xpad) 2 and 5, and an old DirectInput driver
puts both triggers on one axis. Released triggers read -1 in SDL, not 0. So the mapping
is data (:class:`PadMapping`), calibrated by ``e2e-course gamepad-test`` and saved as JSON.
"""
from __future__ import annotations

import json
import os
import sys
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from ..controls import STEERING_MAX, THROTTLE_MAX, Controls
from ..errors import CourseError
from .deps import require

DEFAULT_PATH = Path(os.environ.get("E2E_COURSE_GAMEPAD", Path.home() / ".e2e_course" / "gamepad.json"))
# (steering, left trigger = brake, right trigger = throttle) for SDL's joystick API
DEFAULT_AXES = {"win32": (0, 4, 5), "linux": (0, 2, 5), "darwin": (0, 4, 5)}


class GamepadError(CourseError, RuntimeError):
    """No pad, a pad that does not match the saved mapping, or a bad mapping file."""


@dataclass
class PadMapping:
    """Which axes and buttons mean what; all indices are pygame's (SDL's) joystick indices.

    ``combined_axis`` replaces the two trigger axes when a driver reports both triggers on
    one axis: throttle fraction = ``combined_sign * value``. ``trigger_rest`` is what a
    released trigger reads (-1 in SDL, 0 on some drivers).
    """

    steering_axis: int = 0
    brake_axis: int | None = 4
    throttle_axis: int | None = 5
    combined_axis: int | None = None
    combined_sign: float = -1.0
    steering_sign: float = 1.0
    trigger_rest: float = -1.0
    deadzone: float = 0.08
    trigger_deadzone: float = 0.02
    pause_button: int | None = 7           # Start (pygame on XInput: A0 B1 X2 Y3 LB4 RB5 Back6 Start7)
    quit_button: int | None = 6            # Back
    intervene_button: int | None = None    # supervisor signal on the pad, if wanted
    joystick_name: str | None = None
    joystick_index: int | None = None

    def __post_init__(self):
        for f in ("steering_axis", "brake_axis", "throttle_axis", "combined_axis", "pause_button",
                  "quit_button", "intervene_button", "joystick_index"):
            v = getattr(self, f)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
                raise GamepadError(f"pad mapping field {f!r} must be an index >= 0 or null, got {v!r}")
        if self.combined_axis is None and (self.brake_axis is None or self.throttle_axis is None):
            raise GamepadError("pad mapping needs brake_axis and throttle_axis, or combined_axis")
        for f in ("steering_sign", "combined_sign"):
            if getattr(self, f) not in (1, -1, 1.0, -1.0):
                raise GamepadError(f"pad mapping field {f!r} must be 1 or -1, got {getattr(self, f)!r}")
        if self.trigger_rest not in (-1, 0, -1.0, 0.0):
            raise GamepadError(f"pad mapping field 'trigger_rest' must be -1 or 0, got {self.trigger_rest!r}")
        for f in ("deadzone", "trigger_deadzone"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < 1:
                raise GamepadError(f"pad mapping field {f!r} must be in [0, 1), got {v!r}")

    @classmethod
    def for_platform(cls, platform: str | None = None) -> "PadMapping":
        s, lt, rt = DEFAULT_AXES.get(platform or sys.platform, DEFAULT_AXES["win32"])
        return cls(steering_axis=s, brake_axis=lt, throttle_axis=rt)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict, source: str = "pad mapping") -> "PadMapping":
        if not isinstance(d, dict):
            raise GamepadError(f"{source}: expected a JSON object, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise GamepadError(f"{source}: unknown field(s) {unknown}; expected some of {sorted(known)}")
        try:
            return cls(**d)
        except GamepadError as exc:
            raise GamepadError(f"{source}: {exc}") from None

    def save(self, path=DEFAULT_PATH) -> Path:
        from ..files import atomic_write_json
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(path, self.to_dict())
        return path

    @classmethod
    def load(cls, path=DEFAULT_PATH) -> "PadMapping":
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except FileNotFoundError:
            raise GamepadError(f"{path}: no pad mapping; make one with `e2e-course gamepad-test --save {path}`") from None
        except json.JSONDecodeError as exc:
            raise GamepadError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(d, source=str(path))

    @classmethod
    def load_or_default(cls, path=DEFAULT_PATH) -> "PadMapping":
        """The saved mapping if ``path`` exists, else this platform's SDL defaults."""
        return cls.load(path) if Path(path).is_file() else cls.for_platform()


# -- the mapping functions (exact, tested in tests/test_gta_mapping.py) ------------------------
def apply_deadzone(x: float, deadzone: float) -> float:
    """0 inside ``|x| <= deadzone``, then rescaled so the output still reaches +-1 continuously."""
    x = max(-1.0, min(1.0, float(x)))
    if abs(x) <= deadzone:
        return 0.0
    return (abs(x) - deadzone) / (1.0 - deadzone) * (1.0 if x > 0 else -1.0)


def trigger_fraction(raw: float, rest: float = -1.0, deadzone: float = 0.0) -> float:
    """A trigger axis as 0 (released) .. 1 (fully pressed); SDL reads -1 at rest, 0 on some drivers."""
    frac = (float(raw) + 1.0) / 2.0 if rest == -1 else float(raw)
    return apply_deadzone(max(0.0, min(1.0, frac)), deadzone)


def axes_to_controls(axes, mapping: PadMapping) -> Controls:
    """Raw pygame axis values -> :class:`Controls` in paper units (steering -100..100, throttle -60..60)."""
    m = mapping
    need = max(a for a in (m.steering_axis, m.brake_axis, m.throttle_axis, m.combined_axis) if a is not None)
    if len(axes) <= need:
        raise GamepadError(f"pad reports {len(axes)} axes, the mapping uses axis {need}: "
                           "run `e2e-course gamepad-test` to calibrate this pad")
    steering = apply_deadzone(m.steering_sign * axes[m.steering_axis], m.deadzone)
    if m.combined_axis is not None:
        throttle = apply_deadzone(m.combined_sign * axes[m.combined_axis], m.trigger_deadzone)
    else:
        throttle = (trigger_fraction(axes[m.throttle_axis], m.trigger_rest, m.trigger_deadzone)
                    - trigger_fraction(axes[m.brake_axis], m.trigger_rest, m.trigger_deadzone))
    return Controls.clipped(steering * STEERING_MAX, throttle * THROTTLE_MAX)


def find_moved_axis(rest, held, exclude=()) -> tuple[int, float]:
    """(index, sign) of the axis that moved most between two snapshots (calibration step)."""
    best, delta = None, 0.0
    for i, (a, b) in enumerate(zip(rest, held)):
        if i not in exclude and abs(b - a) > abs(delta):
            best, delta = i, b - a
    if best is None or abs(delta) < 0.5:
        raise GamepadError("no axis moved far enough (push it all the way and hold it while confirming)")
    return best, (1.0 if delta > 0 else -1.0)


def calibrate(rest, stick_right, right_trigger, left_trigger, base: PadMapping | None = None) -> PadMapping:
    """A mapping from four axis snapshots: at rest, stick held fully right, RT held, LT held."""
    base = base or PadMapping.for_platform()
    steer, sign = find_moved_axis(rest, stick_right)
    rt, rt_sign = find_moved_axis(rest, right_trigger, exclude=(steer,))
    lt, lt_sign = find_moved_axis(rest, left_trigger, exclude=(steer,))
    d = base.to_dict()
    d.update(steering_axis=steer, steering_sign=sign)
    if rt == lt:     # one combined trigger axis (DirectInput): RT and LT move it in opposite directions
        if rt_sign == lt_sign:
            raise GamepadError(f"both triggers move axis {rt} the same way: cannot tell throttle from brake")
        d.update(combined_axis=rt, combined_sign=rt_sign, brake_axis=None, throttle_axis=None)
    else:
        rest_value = -1.0 if rest[rt] < -0.5 else 0.0
        d.update(throttle_axis=rt, brake_axis=lt, combined_axis=None, trigger_rest=rest_value)
    return PadMapping.from_dict(d, source="calibration")


# -- reading a real pad ----------------------------------------------------------------------
@dataclass(frozen=True)
class PadState:
    axes: tuple
    buttons: tuple
    pressed: frozenset        # buttons that went down since the previous poll
    controls: Controls


def init_pygame():
    """pygame with joystick input that keeps arriving while the game window has focus."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    pygame = require("pygame", "reading the gamepad")
    if not pygame.display.get_init():
        pygame.display.init()            # event pumping (which updates joysticks) needs it
    pygame.joystick.init()
    return pygame


def list_joysticks() -> list[tuple[int, str]]:
    pygame = init_pygame()
    return [(i, pygame.joystick.Joystick(i).get_name()) for i in range(pygame.joystick.get_count())]


def open_joystick(mapping: PadMapping, index: int | None = None):
    """The pygame joystick the mapping names (by index, checked against the saved name)."""
    pygame = init_pygame()
    found = list_joysticks()
    if not found:
        raise GamepadError("no game controller found: plug in the Xbox pad (Windows: it must show in "
                           "'Set up USB game controllers'), then try `e2e-course gamepad-test`")
    index = mapping.joystick_index if index is None else index
    if index is None:
        # a virtual pad (vgamepad) also appears as a joystick: prefer the saved name
        named = [i for i, n in found if mapping.joystick_name and n == mapping.joystick_name]
        index = named[0] if named else found[0][0]
    if index >= len(found):
        raise GamepadError(f"joystick {index} not present; connected: {found}")
    js = pygame.joystick.Joystick(index)
    js.init()
    return js


def _pump_joystick_events() -> None:
    """Update joystick state; drop the joystick events nobody reads so the SDL queue stays small."""
    pygame = init_pygame()
    pygame.event.pump()
    pygame.event.clear(eventtype=[pygame.JOYAXISMOTION, pygame.JOYBALLMOTION, pygame.JOYHATMOTION,
                                  pygame.JOYBUTTONDOWN, pygame.JOYBUTTONUP])


class GamepadReader:
    """Polls one pad: axes, buttons, newly pressed buttons and the mapped :class:`Controls`.

    ``joystick`` is anything with pygame's Joystick methods (``get_numaxes``, ``get_axis``,
    ``get_numbuttons``, ``get_button``, ``get_name``); ``pump`` updates it (pygame's
    ``event.pump``). Both are injectable, so tests use a scripted fake pad.
    """

    def __init__(self, mapping: PadMapping | None = None, joystick=None, pump=None, index: int | None = None):
        self.mapping = mapping or PadMapping.load_or_default()
        if joystick is None:
            joystick = open_joystick(self.mapping, index)
            pump = pump or _pump_joystick_events
        self.joystick, self.pump = joystick, pump or (lambda: None)
        self._down: tuple = ()
        self._touched: set = set()
        self.last: PadState | None = None

    @property
    def name(self) -> str:
        return self.joystick.get_name()

    def poll(self) -> PadState:
        self.pump()
        js = self.joystick
        axes = [float(js.get_axis(i)) for i in range(js.get_numaxes())]
        if self.mapping.combined_axis is None and self.mapping.trigger_rest == -1:
            # some SDL drivers read a trigger as exactly 0 until it is first touched: that is "released"
            for a in (self.mapping.brake_axis, self.mapping.throttle_axis):
                if a < len(axes) and a not in self._touched:
                    if axes[a] == 0.0:
                        axes[a] = -1.0
                    else:
                        self._touched.add(a)
        axes = tuple(axes)
        buttons = tuple(bool(js.get_button(i)) for i in range(js.get_numbuttons()))
        before = self._down
        pressed = frozenset(i for i, b in enumerate(buttons) if b and not (i < len(before) and before[i]))
        self._down = buttons
        self.last = PadState(axes, buttons, pressed, axes_to_controls(axes, self.mapping))
        return self.last

    def was_pressed(self, state: PadState, which: str) -> bool:
        """``which`` in pause, quit, intervene: did that mapped button go down this poll?"""
        button = getattr(self.mapping, f"{which}_button")
        return button is not None and button in state.pressed

    def close(self) -> None:
        quit_ = getattr(self.joystick, "quit", None)
        if quit_ is not None:
            try:
                quit_()
            except Exception:
                pass
