"""Checks for the exercises of notebook 05 (GTA V, the pad, the keyboard, takeovers).

Each ``check_*`` function takes the learner's answer, prints whether it is right (with a hint
when it is not) and returns True or False; none raises on a wrong or missing answer, so a
notebook runs from top to bottom before any exercise is done.
"""
from __future__ import annotations

from .answers import correct, integer, not_yet, number

PAPER_REGION = (701, 141)          # width, height of the paper's grab, sky already cut off
PAD_PREDICTION = (0.9, -0.7)      # exercise 1: the network's throttle / 60, once forward, once braking


def course_pad_bytes(throttle_norm: float) -> tuple[int, int]:
    """(right trigger, left trigger) bytes the virtual Xbox pad gets when the model predicts
    ``throttle_norm`` (throttle / 60): the course's inference rule, then the pad's mapping."""
    from types import SimpleNamespace

    from ..drive.drivers.model import ModelDriver
    from ..gta.vpad import xusb_values
    from ..presets import STEERING_GAIN, THROTTLE_CAP
    rule = SimpleNamespace(steering_gain=STEERING_GAIN, throttle_cap=THROTTLE_CAP)   # no checkpoint needed
    controls = ModelDriver.controls_from_prediction(rule, 0.0, throttle_norm).controls
    _, left, right = xusb_values(controls)
    return right, left


def check_pad_bytes(right_trigger, left_trigger, prediction=PAD_PREDICTION) -> bool:
    """Exercise 1: the right-trigger (throttle) byte the virtual pad gets for the first network
    throttle in ``prediction`` and the left-trigger (brake) byte for the second (both 0..255)."""
    from ..gta.vpad import XUSB_TRIGGER_MAX
    from ..presets import THROTTLE_CAP
    rt, lt = integer(right_trigger), integer(left_trigger)
    if rt is None or lt is None:
        return not_yet("give two whole numbers 0..255: the right trigger's byte, then the left trigger's; "
                       "section 7's table shows how a prediction becomes bytes")
    want_rt, _ = course_pad_bytes(prediction[0])
    _, want_lt = course_pad_bytes(prediction[1])
    if (rt, lt) == (want_rt, want_lt):
        return correct(f"RT {want_rt}, LT {want_lt}: the cap acts on the prediction in paper units, before the "
                       "pad; braking is never capped")
    if (lt, rt) == (want_rt, want_lt):
        return not_yet("the right trigger is the throttle, the left one the brake: swap them")
    if rt != want_rt and rt == round(max(prediction[0], 0.0) * XUSB_TRIGGER_MAX):
        return not_yet("the throttle cap acts before the pad: apply the course's inference rule to the "
                       "prediction first (ModelDriver.controls_from_prediction)")
    if rt == want_rt and lt == round(-min(prediction[1], 0.0) * THROTTLE_CAP * XUSB_TRIGGER_MAX):
        return not_yet("the throttle byte is right; for the brake: does the course's cap touch braking?")
    if rt == want_rt:
        return not_yet("the throttle byte is right; for the brake: its paper units, then the trigger's travel "
                       "(xusb_values rounds half away from zero)")
    return not_yet("first paper units (the prediction x 60, then the cap), then the trigger's 0..255 travel "
                   "(xusb_values in e2e_course/gta/vpad.py)")


def check_tag_mapping(mapping) -> bool:
    """Exercise 2: a :class:`~e2e_course.gta.gamepad.PadMapping` whose three strategy tags are on
    the D-pad (buttons 11-14 of :data:`~e2e_course.gta.gamepad.XBOX_BUTTONS`, read through SDL's
    GameController mapping) and which keeps pause on Start and quit on Back."""
    from ..gta.gamepad import TAG_STRATEGIES, XBOX_BUTTONS, GamepadError, PadMapping
    if isinstance(mapping, dict):
        try:
            mapping = PadMapping.from_dict(mapping, source="your mapping")
        except GamepadError as exc:
            return not_yet(f"PadMapping refuses it: {exc}")
    if not isinstance(mapping, PadMapping):
        return not_yet("give a PadMapping (or its dict), e.g. PadMapping(tag_buttons={...})")
    dpad = {XBOX_BUTTONS.index(n) for n in ("DpadUp", "DpadDown", "DpadLeft", "DpadRight")}
    tags = mapping.tag_buttons
    missing = [k for k in TAG_STRATEGIES if tags.get(k) is None]
    if missing:
        return not_yet(f"no button tags {missing}: every one of the paper's three strategies needs one")
    off = {k: b for k, b in tags.items() if b not in dpad}
    if off:
        return not_yet(f"{off} are not D-pad buttons; the D-pad is {sorted(dpad)} in XBOX_BUTTONS order")
    if (mapping.pause_button, mapping.quit_button) != (7, 6):
        return not_yet("keep pause on Start (7) and quit on Back (6)")
    return correct(f"tags {mapping.tag_legend()}; the D-pad reads as buttons only through SDL's "
                         "GameController mapping")


def check_paper_region(region, window=(800, 600)) -> bool:
    """Exercise 3: ``--region LEFT TOP WIDTH HEIGHT`` (relative to the game window of size
    ``window``) for the paper's 701x141 strip, horizontally centred, its bottom edge 60 px above
    the window's bottom edge."""
    try:
        left, top, width, height = (int(v) for v in region)
    except (TypeError, ValueError):
        return not_yet("give four integers: (left, top, width, height) inside the window")
    ww, wh = window
    if (width, height) != PAPER_REGION:
        return not_yet(f"the paper's strip is {PAPER_REGION[0]}x{PAPER_REGION[1]}, not {width}x{height}")
    want_left, want_top = (ww - width) // 2, wh - 60 - height
    if abs(left - want_left) > 1:
        return not_yet(f"centred in a {ww} px wide window the strip starts at (window width - 701) / 2")
    if top != want_top:
        return not_yet(f"its bottom edge is at top + {height}: that should be {wh} - 60")
    return correct(f"--window 'Grand Theft Auto V' --region {left} {top} {width} {height}; the capture refuses "
                         "it with the sizes named if the window is smaller")


def check_next_mix(mix, recorded=None, lane_departures: int = 5, collisions: int = 1) -> bool:
    """Exercise 4: the strategy mix to record next (percent of lane_center, recovery, braking), after
    an evaluation with ``lane_departures`` and ``collisions``, starting from the ``recorded`` mix
    of your tagged recording (default the paper's 45/20/35)."""
    from ..evaluation.metrics import propose_mix
    from ..presets import DEFAULT_MIX
    start = dict(recorded or DEFAULT_MIX)
    want, why = propose_mix({"lane_departures": lane_departures, "collisions": collisions}, start)
    if not isinstance(mix, dict) or set(mix) != set(want):
        return not_yet(f"give a dict with the keys {sorted(want)} in percent")
    if any(number(mix[k]) is None for k in want):
        return not_yet("every value must be a number (percent)")
    if all(abs(float(mix[k]) - want[k]) < 0.5 for k in want):
        return correct(why)
    return not_yet("which failure dominates? propose_mix moves 10 points from lane_center to the "
                              "strategy that teaches the answer to it")


def check_my_recording(path) -> bool:
    """Exercise 5: your own recording (``e2e-course record-human --out PATH``): a person's labels,
    and all three of the paper's strategies tagged."""
    from ..data.dataset import DatasetError, open_dataset
    from ..data.dataset import PAPER_STRATEGIES
    try:
        ds = open_dataset(path)
    except DatasetError as exc:
        return not_yet(f"{exc}")
    settings = ds.manifest.get("settings", {})
    if settings.get("labels") != "human":
        return not_yet("this dataset was not recorded by a person (settings.labels is not 'human'): "
                                  "use e2e-course record-human")
    names = set(ds.strategies.tolist())
    missing = [k for k in PAPER_STRATEGIES if k not in names]
    if missing:
        return not_yet(f"no frames tagged {missing}: press 1/2/3 (keyboard) or A/X/B (pad) while you "
                                  "drive each strategy")
    return correct(f"{len(ds)} frames by {settings.get('driver')}, all three strategies tagged")
