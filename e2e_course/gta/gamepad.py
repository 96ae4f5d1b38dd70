"""Reading an Xbox pad through pygame-ce (SDL) (notebook 05).

Steering is the left stick's X axis, mapped to -100..100 after a deadzone; throttle is
right trigger minus left trigger, mapped to -60..60 (negative = brake), as in the paper.

Two ways to read a pad, chosen per pad by :func:`open_pad`:

* **SDL GameController** (the default wherever SDL knows the pad, i.e. every Xbox pad): named
  sticks, triggers and buttons (``pygame._sdl2.controller``), the same on every OS: triggers
  read 0 (released) .. 1, buttons come in one Xbox order (:data:`XBOX_BUTTONS`);
* **joystick axes** (the fallback, or ``api: "joystick"``): SDL's raw numbered axes. Drivers
  number them differently: on Windows (XInput) the triggers are usually separate axes 4 (LT)
  and 5 (RT), on Linux (xpad) 2 and 5, and an old DirectInput driver puts both triggers on
  one axis; released triggers read -1, not 0. That mapping is data (:class:`PadMapping`),
  calibrated by ``e2e-course gamepad-test --calibrate`` and saved as JSON.

Buttons also tag the recorded frames with the driving strategy (``tag_buttons``: A
lane_center, X recovery, B braking by default; :func:`next_strategy`).
"""
from __future__ import annotations

import json
import os
import sys
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from ..controls import STEERING_MAX, THROTTLE_MAX, Controls
from ..data.dataset import PAPER_STRATEGIES
from ..errors import CourseError
from ..files import atomic_write_json
from .deps import require

DEFAULT_PATH = Path(os.environ.get("E2E_COURSE_GAMEPAD", Path.home() / ".e2e_course" / "gamepad.json"))
# (steering, left trigger = brake, right trigger = throttle) for SDL's joystick API
DEFAULT_AXES = {"win32": (0, 4, 5), "linux": (0, 2, 5), "darwin": (0, 4, 5)}
APIS = ("auto", "controller", "joystick")
TAG_STRATEGIES = PAPER_STRATEGIES        # the pad's tag buttons: the paper's three, as in the expert's mix
TAG_MODES = ("toggle", "hold")
DEFAULT_TAGS = {"lane_center": 0, "recovery": 2, "braking": 1}    # A, X, B
UNTAGGED = "human"
# Button indices as XInput's joystick API numbers them (pygame on Windows), which the
# GameController reading reports on every OS; the D-pad only exists as buttons there.
XBOX_BUTTONS = ("A", "B", "X", "Y", "LB", "RB", "Back", "Start", "LS", "RS", "Guide",
                "DpadUp", "DpadDown", "DpadLeft", "DpadRight")
# SDL's SDL_GameControllerButton number of each of XBOX_BUTTONS (SDL counts A B X Y Back Guide Start
# LS RS LB RB, then the D-pad up, down, left, right)
SDL_BUTTON_OF = (0, 1, 2, 3, 9, 10, 4, 6, 7, 8, 5, 11, 12, 13, 14)
CONTROLLER_AXES = ("left stick X", "left stick Y", "right stick X", "right stick Y", "LT", "RT")
SDL_AXIS_MAX = 32767.0


def button_name(i: int) -> str:
    """``"A (button 0)"``: the Xbox name of a button index, where it has one."""
    return f"{XBOX_BUTTONS[i]} (button {i})" if 0 <= i < len(XBOX_BUTTONS) else f"button {i}"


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
    api: str = "auto"                      # auto: SDL GameController if SDL knows the pad, else joystick axes
    tag_buttons: dict = field(default_factory=lambda: dict(DEFAULT_TAGS))    # strategy -> button
    tag_mode: str = "toggle"               # toggle: press to set, again to clear; hold: tagged while held

    def __post_init__(self):
        for f in ("steering_axis", "brake_axis", "throttle_axis", "combined_axis", "pause_button",
                  "quit_button", "intervene_button", "joystick_index"):
            v = getattr(self, f)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
                raise GamepadError(f"pad mapping field {f!r} must be an index >= 0 or null, got {v!r}")
        if self.api not in APIS:
            raise GamepadError(f"pad mapping field 'api' must be one of {APIS}, got {self.api!r}")
        if self.tag_mode not in TAG_MODES:
            raise GamepadError(f"pad mapping field 'tag_mode' must be one of {TAG_MODES}, got {self.tag_mode!r}")
        self._check_tags()
        self._check_buttons_unique()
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

    def _check_tags(self) -> None:
        if not isinstance(self.tag_buttons, dict):
            raise GamepadError(f"pad mapping field 'tag_buttons' must be an object strategy -> button, "
                               f"got {self.tag_buttons!r}")
        bad = sorted(set(self.tag_buttons) - set(TAG_STRATEGIES))
        if bad:
            raise GamepadError(f"pad mapping field 'tag_buttons': unknown strategy {bad}; expected some of "
                               f"{list(TAG_STRATEGIES)}")
        for k, v in self.tag_buttons.items():
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
                raise GamepadError(f"pad mapping field 'tag_buttons[{k!r}]' must be a button index >= 0 or null, "
                                   f"got {v!r}")

    def button_roles(self) -> list[tuple[str, int]]:
        """(setting, button) for every mapped button: pause, quit, intervene and the strategy tags."""
        roles = [(f, getattr(self, f)) for f in ("pause_button", "quit_button", "intervene_button")]
        roles += [(f"tag_buttons[{k!r}]", v) for k, v in self.tag_buttons.items()]
        return [(name, b) for name, b in roles if b is not None]

    def _check_buttons_unique(self) -> None:
        seen: dict[int, str] = {}
        for name, b in self.button_roles():
            if b in seen:
                raise GamepadError(f"pad mapping: {button_name(b)} is mapped twice, as {seen[b]} and as {name}; "
                                   "give each its own button (`e2e-course gamepad-test --calibrate --save`, "
                                   "or edit the mapping file)")
            seen[b] = name

    def tag_legend(self) -> str:
        """``"A lane_center, X recovery, B braking (toggle)"``: what the tag buttons do."""
        parts = [f"{button_name(b).split(' (')[0]} {k}" for k, b in self.tag_buttons.items() if b is not None]
        return (", ".join(parts) + f" ({self.tag_mode})") if parts else "no tag buttons"

    @classmethod
    def for_platform(cls, platform: str | None = None) -> "PadMapping":
        s, lt, rt = DEFAULT_AXES.get(platform or sys.platform, DEFAULT_AXES["win32"])
        return cls(steering_axis=s, brake_axis=lt, throttle_axis=rt)

    def for_controller(self) -> "PadMapping":
        """This mapping read through SDL's GameController API: the axes of :class:`ControllerPad`
        (left stick X = 0, LT = 4, RT = 5, triggers 0..1); deadzones and buttons are kept."""
        return replace(self, steering_axis=0, brake_axis=4, throttle_axis=5, combined_axis=None,
                       steering_sign=1.0, trigger_rest=0.0)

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


def next_strategy(current: str, buttons, pressed, mapping: PadMapping, default: str = UNTAGGED) -> str:
    """The strategy tag after one poll (notebook 05).

    ``toggle``: a tag button pressed this poll (``pressed``) sets its strategy, or clears it
    back to ``default`` if it was already set. ``hold``: the strategy of the first tag
    button held down now (``buttons``), else ``default``.
    """
    tags = [(k, b) for k, b in mapping.tag_buttons.items() if b is not None]
    if mapping.tag_mode == "hold":
        held = [k for k, b in tags if b < len(buttons) and buttons[b]]
        return held[0] if held else default
    for k, b in tags:
        if b in pressed:
            return default if current == k else k
    return current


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


def joystick_index(mapping: PadMapping, index: int | None = None) -> int:
    """The pygame device index the mapping names (by index, else by the saved name, else the first)."""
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
    return index


def open_joystick(mapping: PadMapping, index: int | None = None):
    """The pygame joystick the mapping names (by index, checked against the saved name)."""
    pygame = init_pygame()
    js = pygame.joystick.Joystick(joystick_index(mapping, index))
    js.init()
    return js


class ControllerPad:
    """An SDL GameController (``pygame._sdl2.controller.Controller``, or a fake with its
    ``get_axis``/``get_button``/``name``) seen through the joystick methods the reader polls.

    Axes: :data:`CONTROLLER_AXES` (sticks -1..1, triggers 0 released .. 1); buttons: the Xbox
    order of :data:`XBOX_BUTTONS`, whatever the OS and driver.
    """

    def __init__(self, controller):
        self.controller = controller

    def get_name(self) -> str:
        name = self.controller.name
        return name() if callable(name) else str(name)

    def get_numaxes(self) -> int:
        return len(CONTROLLER_AXES)

    def get_axis(self, i: int) -> float:
        return max(-1.0, min(1.0, float(self.controller.get_axis(i)) / SDL_AXIS_MAX))

    def get_numbuttons(self) -> int:
        return len(XBOX_BUTTONS)

    def get_button(self, i: int) -> bool:
        return bool(self.controller.get_button(SDL_BUTTON_OF[i]))

    def quit(self) -> None:
        self.controller.quit()


def _controller_module():
    init_pygame()
    controller = require("pygame._sdl2.controller", "reading the pad with SDL's GameController mapping")
    if not controller.get_init():
        controller.init()
    return controller


def open_pad(mapping: PadMapping, index: int | None = None):
    """``(api, device)``: the pad through SDL's GameController API where SDL knows it (and
    ``mapping.api`` allows), else through the joystick API with the mapping's axes."""
    i = joystick_index(mapping, index)
    if mapping.api != "joystick":
        controller = _controller_module()
        if controller.is_controller(i):
            return "controller", ControllerPad(controller.Controller(i))
        if mapping.api == "controller":
            name = dict(list_joysticks())[i]
            raise GamepadError(f"pad mapping api 'controller': SDL has no GameController mapping for pad {name!r}; "
                               "set \"api\": \"auto\" (or \"joystick\") in the mapping file and calibrate with "
                               "`e2e-course gamepad-test --calibrate --save`, or give SDL a mapping in "
                               "$SDL_GAMECONTROLLERCONFIG")
    return "joystick", open_joystick(mapping, i)


def _pump_joystick_events() -> None:
    """Update pad state; drop the pad events nobody reads so the SDL queue stays small."""
    pygame = init_pygame()
    pygame.event.pump()
    pygame.event.clear(eventtype=[pygame.JOYAXISMOTION, pygame.JOYBALLMOTION, pygame.JOYHATMOTION,
                                  pygame.JOYBUTTONDOWN, pygame.JOYBUTTONUP, pygame.CONTROLLERAXISMOTION,
                                  pygame.CONTROLLERBUTTONDOWN, pygame.CONTROLLERBUTTONUP])


class GamepadReader:
    """Polls one pad: axes, buttons, newly pressed buttons and the mapped :class:`Controls`.

    ``joystick`` is anything with pygame's Joystick methods (``get_numaxes``, ``get_axis``,
    ``get_numbuttons``, ``get_button``, ``get_name``); ``controller`` anything with pygame's
    GameController methods (``get_axis``, ``get_button``, ``name``), read as a
    :class:`ControllerPad`; ``pump`` updates either (pygame's ``event.pump``). All are
    injectable, so tests use scripted fake pads. With none given, :func:`open_pad` picks.
    :attr:`api` says which reading is used (``"controller"`` or ``"joystick"``).
    """

    def __init__(self, mapping: PadMapping | None = None, joystick=None, pump=None, index: int | None = None,
                 controller=None):
        self.mapping = mapping or PadMapping.load_or_default()
        if controller is not None:
            self.api, joystick = "controller", ControllerPad(controller)
        elif joystick is not None:
            self.api = "joystick"
        else:
            self.api, joystick = open_pad(self.mapping, index)
            pump = pump or _pump_joystick_events
        if self.api == "controller":
            self.mapping = self.mapping.for_controller()
        self.joystick, self.pump = joystick, pump or (lambda: None)
        self._down: tuple = ()
        self._touched: set = set()
        self.last: PadState | None = None

    @property
    def name(self) -> str:
        return self.joystick.get_name()

    def describe(self) -> str:
        """Which mapping reads the pad, in one line (``e2e-course gamepad-test`` prints it)."""
        m = self.mapping
        if self.api == "controller":
            return ("SDL GameController mapping: named sticks, triggers and buttons, the same on every OS "
                    f"(steering = left stick X, throttle = RT - LT; {m.tag_legend()})")
        triggers = (f"combined trigger axis {m.combined_axis}" if m.combined_axis is not None
                    else f"LT axis {m.brake_axis}, RT axis {m.throttle_axis}, released = {m.trigger_rest:g}")
        return (f"joystick axes (SDL does not know this pad, or the mapping says api 'joystick'): steering axis "
                f"{m.steering_axis} (sign {m.steering_sign:+g}), {triggers}; calibrate with "
                f"`e2e-course gamepad-test --calibrate --save`; {m.tag_legend()}")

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
