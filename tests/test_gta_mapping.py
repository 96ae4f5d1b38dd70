"""Exact mappings: pad axes -> Controls, Controls -> vgamepad / vJoy ranges; mapping files; lazy imports."""
import json
import subprocess
import sys

import pytest

from e2e_course.controls import FULL_BRAKE, NEUTRAL, Controls
from e2e_course.gta import GTADependencyError
from e2e_course.gta.capture import CaptureError, check_region, find_window_region
from e2e_course.gta.fakes import ScriptedJoystick, pad_frame
from e2e_course.gta.gamepad import (
    GamepadError,
    GamepadReader,
    PadMapping,
    apply_deadzone,
    axes_to_controls,
    calibrate,
    trigger_fraction,
)
from e2e_course.gta.keys import KeyPoller
from e2e_course.gta.vpad import (
    VJOY_CENTRE,
    VJOY_MAX,
    VJOY_MIN,
    MemoryVirtualPad,
    VJoyVirtualPad,
    XboxVirtualPad,
    open_virtual_pad,
    vjoy_axis,
    vjoy_pedal,
    vjoy_values,
    xusb_values,
)


def test_deadzone_is_zero_inside_and_continuous_outside():
    assert apply_deadzone(0.05, 0.1) == 0.0
    assert apply_deadzone(-0.1, 0.1) == 0.0
    assert apply_deadzone(0.55, 0.1) == pytest.approx(0.5)
    assert apply_deadzone(-0.55, 0.1) == pytest.approx(-0.5)
    assert apply_deadzone(1.0, 0.1) == 1.0
    assert apply_deadzone(-1.0, 0.1) == -1.0
    assert apply_deadzone(1.7, 0.1) == 1.0          # out-of-range raw values saturate
    assert apply_deadzone(0.1 + 1e-9, 0.1) == pytest.approx(0.0, abs=1e-8)


def test_trigger_fraction_for_both_rest_conventions():
    assert trigger_fraction(-1.0) == 0.0            # SDL: released trigger reads -1
    assert trigger_fraction(0.0) == 0.5
    assert trigger_fraction(1.0) == 1.0
    assert trigger_fraction(0.0, rest=0.0) == 0.0   # drivers that rest at 0
    assert trigger_fraction(0.5, rest=0.0) == 0.5
    assert trigger_fraction(-0.3, rest=0.0) == 0.0


def test_axes_to_controls_exact_paper_units():
    m = PadMapping(steering_axis=0, brake_axis=4, throttle_axis=5, deadzone=0.0, trigger_deadzone=0.0)
    rest = [0.0, 0.0, 0.0, 0.0, -1.0, -1.0]
    assert axes_to_controls(rest, m) == NEUTRAL
    assert axes_to_controls([1.0, 0, 0, 0, -1, -1], m) == Controls(100, 0)
    assert axes_to_controls([-0.5, 0, 0, 0, -1, -1], m) == Controls(-50, 0)
    assert axes_to_controls([0, 0, 0, 0, -1, 1.0], m) == Controls(0, 60)      # RT full
    assert axes_to_controls([0, 0, 0, 0, 1.0, -1], m) == Controls(0, -60)     # LT full
    assert axes_to_controls([0, 0, 0, 0, 1.0, 1.0], m) == Controls(0, 0)      # RT - LT
    assert axes_to_controls([0, 0, 0, 0, -1, 0.0], m) == Controls(0, 30)
    # with the default 0.08 deadzone a stick half way gives (0.5-0.08)/0.92 of full
    d = PadMapping()
    assert axes_to_controls([0.5, 0, 0, 0, -1, -1], d).steering == pytest.approx(100 * 0.42 / 0.92)


def test_combined_trigger_axis_and_inverted_steering():
    m = PadMapping(steering_axis=0, combined_axis=2, combined_sign=-1.0, brake_axis=None, throttle_axis=None,
                   steering_sign=-1.0, deadzone=0.0, trigger_deadzone=0.0)
    assert axes_to_controls([0.25, 0, -1.0], m) == Controls(-25, 60)    # RT pushes the shared axis negative
    assert axes_to_controls([0.0, 0, 0.5], m) == Controls(0, -30)


def test_axes_to_controls_names_missing_axis():
    with pytest.raises(GamepadError, match="reports 3 axes.*axis 5"):
        axes_to_controls([0.0, 0.0, 0.0], PadMapping())


def test_xusb_mapping_exact():
    assert xusb_values(NEUTRAL) == (0, 0, 0)
    assert xusb_values(Controls(100, 60)) == (32767, 0, 255)
    assert xusb_values(Controls(-100, -60)) == (-32767, 255, 0)
    assert xusb_values(FULL_BRAKE) == (0, 255, 0)
    assert xusb_values(Controls(50, 30)) == (16384, 0, 128)      # 16383.5 and 127.5 round away from 0
    assert xusb_values(Controls(-50, -30)) == (-16384, 128, 0)
    assert xusb_values(Controls(1, 0.1)) == (328, 0, 0)          # 327.67 -> 328; 0.425 -> 0


def test_vjoy_mapping_exact():
    assert (VJOY_MIN, VJOY_CENTRE, VJOY_MAX) == (0x1, 0x4000, 0x8000)
    assert vjoy_axis(-1.0) == 0x1 and vjoy_axis(0.0) == 0x4000 and vjoy_axis(1.0) == 0x8000
    assert vjoy_axis(0.5) == 0x4000 + 0x2000
    assert vjoy_axis(-0.5) == 0x4000 - 8192                     # 16383 * 0.5 = 8191.5 -> 8192
    assert vjoy_pedal(0.0) == 0x1 and vjoy_pedal(1.0) == 0x8000
    assert vjoy_values(NEUTRAL) == (0x4000, 0x1, 0x1)
    assert vjoy_values(Controls(100, 60)) == (0x8000, 0x8000, 0x1)
    assert vjoy_values(Controls(-100, -60)) == (0x1, 0x1, 0x8000)
    assert vjoy_values(FULL_BRAKE) == (0x4000, 0x1, 0x8000)


def test_mapping_json_round_trip_and_errors(tmp_path):
    m = PadMapping(steering_axis=1, brake_axis=2, throttle_axis=3, deadzone=0.1, joystick_name="Pad X")
    path = m.save(tmp_path / "sub" / "pad.json")
    assert json.loads(path.read_text())["brake_axis"] == 2
    assert PadMapping.load(path) == m
    assert not list(path.parent.glob("*.tmp"))                  # atomic write left no temp file
    path.write_text(json.dumps({**m.to_dict(), "deadzone": 1.5}))
    with pytest.raises(GamepadError, match=r"pad.json.*'deadzone'"):
        PadMapping.load(path)
    path.write_text(json.dumps({"steering_axiz": 0}))
    with pytest.raises(GamepadError, match="unknown field.*steering_axiz"):
        PadMapping.load(path)
    path.write_text("{not json")
    with pytest.raises(GamepadError, match="not valid JSON"):
        PadMapping.load(path)
    with pytest.raises(GamepadError, match="gamepad-test --save"):
        PadMapping.load(tmp_path / "missing.json")
    assert PadMapping.load_or_default(tmp_path / "missing.json") == PadMapping.for_platform()


def test_platform_defaults_differ_for_triggers():
    assert (PadMapping.for_platform("win32").brake_axis, PadMapping.for_platform("win32").throttle_axis) == (4, 5)
    assert (PadMapping.for_platform("linux").brake_axis, PadMapping.for_platform("linux").throttle_axis) == (2, 5)


def test_calibration_finds_axes_signs_and_rest():
    rest = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0]                        # Linux xpad layout
    right = [-0.98, 0.0, -1.0, 0.0, 0.0, -1.0]                     # this pad's X axis is inverted
    rt = [0.0, 0.0, -1.0, 0.0, 0.0, 1.0]
    lt = [0.0, 0.0, 1.0, 0.0, 0.0, -1.0]
    m = calibrate(rest, right, rt, lt)
    assert (m.steering_axis, m.steering_sign, m.throttle_axis, m.brake_axis, m.trigger_rest) == (0, -1.0, 5, 2, -1.0)
    assert axes_to_controls(right, m).steering == pytest.approx(100 * (0.98 - 0.08) / 0.92)
    assert axes_to_controls(rt, m) == Controls(0, 60)
    combined = calibrate([0, 0, 0.0], [1.0, 0, 0.0], [0, 0, -1.0], [0, 0, 1.0])
    assert (combined.combined_axis, combined.combined_sign) == (2, -1.0)
    with pytest.raises(GamepadError, match="no axis moved"):
        calibrate(rest, rest, rt, lt)


def test_reader_buttons_are_edge_triggered_and_untouched_trigger_reads_released():
    frames = [([0.0, 0, 0, 0, 0.0, 0.0], {7}),      # SDL quirk: triggers read 0 before first touch
              ([0.0, 0, 0, 0, 0.0, 0.0], {7}),
              ([0.0, 0, 0, 0, -1.0, -0.5], set()),  # RT touched
              ([0.0, 0, 0, 0, 0.0, 0.0], {6})]      # now 0.0 really is half pressed
    js = ScriptedJoystick(frames)
    r = GamepadReader(PadMapping(deadzone=0.0, trigger_deadzone=0.0), joystick=js, pump=js.advance)
    s = r.poll()
    assert s.controls == NEUTRAL and r.was_pressed(s, "pause")
    s = r.poll()
    assert not r.was_pressed(s, "pause")              # still held: not a new press
    s = r.poll()
    assert s.controls == Controls(0, 15)
    s = r.poll()
    assert s.controls == Controls(0, 0) and r.was_pressed(s, "quit")    # LT 0.5 - RT 0.5


def test_pad_frame_helper_matches_layout():
    js = ScriptedJoystick([pad_frame(0.25, rt=1.0, lt=0.0)])
    r = GamepadReader(PadMapping(deadzone=0.0, trigger_deadzone=0.0), joystick=js, pump=js.advance)
    assert r.poll().controls == Controls(25, 60)


def test_key_poller_edges_and_names():
    seq = iter([False, True, True, False, True])
    k = KeyPoller("f8", is_down=lambda: next(seq))
    assert [k.poll() for _ in range(5)] == [False, True, False, False, True]
    with pytest.raises(ValueError, match="supervisor key"):
        KeyPoller("F99", is_down=lambda: False)


def test_windows_only_parts_fail_with_install_hint():
    if sys.platform == "win32":
        pytest.skip("Linux/macOS behaviour")
    with pytest.raises(GTADependencyError, match="vgamepad.*pip install vgamepad"):
        XboxVirtualPad()
    with pytest.raises(GTADependencyError, match="vJoy|pyvjoystick"):
        VJoyVirtualPad()
    with pytest.raises(GTADependencyError, match="no virtual controller"):
        open_virtual_pad("auto")
    assert isinstance(open_virtual_pad("memory"), MemoryVirtualPad)
    with pytest.raises(CaptureError, match="needs Windows"):
        find_window_region("Grand Theft Auto V")


def test_import_never_needs_windows_packages():
    code = ("import sys, e2e_course, e2e_course.gta, e2e_course.drive.backends.gta, e2e_course.drive.drivers.gamepad, "
            "e2e_course.gta.vpad, e2e_course.gta.capture, e2e_course.commands.gamepad; "
            "bad = [m for m in ('vgamepad', 'dxcam', 'pyvjoy', 'pyvjoystick', 'mss', 'pygame') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_check_region():
    assert check_region((1, 2, 3, 4)) == (1, 2, 3, 4)
    with pytest.raises(CaptureError, match="positive"):
        check_region((0, 0, 0, 10))
    with pytest.raises(CaptureError, match="left, top, width, height"):
        check_region((0, 0, 10))


class _FakeUser32:
    """Stands in for ctypes.windll.user32: writes RECT/POINT through the byref'd structures."""

    def __init__(self, titles):
        self.titles = titles        # hwnd -> (title, client (w, h), origin (x, y))

    def FindWindowW(self, cls, title):
        return next((h for h, (t, _, _) in self.titles.items() if t == title), 0)

    def EnumWindows(self, callback, lparam):
        for h in self.titles:
            if not callback(h, lparam):
                break
        return True

    def GetWindowTextLengthW(self, h):
        return len(self.titles[h][0])

    def IsWindowVisible(self, h):
        return True

    def GetWindowTextW(self, h, buf, n):
        buf.value = self.titles[h][0][: n - 1]
        return len(buf.value)

    def IsIconic(self, h):
        return False

    def GetClientRect(self, h, ref):
        rect = ref._obj
        rect.left, rect.top, (rect.right, rect.bottom) = 0, 0, self.titles[h][1]
        return True

    def ClientToScreen(self, h, ref):
        pt = ref._obj
        pt.x, pt.y = pt.x + self.titles[h][2][0], pt.y + self.titles[h][2][1]
        return True


def test_find_window_region_exact_title_with_fake_user32():
    u = _FakeUser32({11: ("Grand Theft Auto V", (800, 600), (8, 31)), 12: ("Other", (10, 10), (0, 0))})
    assert find_window_region("Grand Theft Auto V", user32=u) == (8, 31, 800, 600)
    assert find_window_region("Other", user32=u) == (0, 0, 10, 10)


def test_gamepad_test_calibration_and_live_view():
    import io

    from e2e_course.commands.gamepad import format_state, live, run_calibration
    rest = [0.0, 0.0, -1.0, 0.0, 0.0, -1.0]
    held = {"stick": [1.0, 0.0, -1.0, 0.0, 0.0, -1.0], "rt": [0.0, 0.0, -1.0, 0.0, 0.0, 1.0],
            "lt": [0.0, 0.0, 1.0, 0.0, 0.0, -1.0]}
    frames = []
    for axes in (held["stick"], held["rt"], held["lt"], rest):
        frames += [(axes, set())] * 2                     # each step: one poll to settle, one snapshot
    frames += [(rest, set()), (rest, {9})]                # pause = button 9
    frames += [(rest, set()), (rest, set()), (rest, {8})]  # quit = button 8
    for tag in (3, 4, 5):                                 # lane_center Y, recovery LB, braking RB
        frames += [(rest, set()), (rest, {tag})]
    js = ScriptedJoystick(frames, name="Test pad")
    reader = GamepadReader(PadMapping(), joystick=js, pump=js.advance)
    prompts, said = [], []
    m = run_calibration(reader, confirm=prompts.append, sleep=lambda s: None, say=said.append)
    assert len(prompts) == 4 and "RIGHT" in prompts[0]
    assert (m.steering_axis, m.brake_axis, m.throttle_axis, m.pause_button, m.quit_button) == (0, 2, 5, 9, 8)
    assert m.tag_buttons == {"lane_center": 3, "recovery": 4, "braking": 5} and m.api == "joystick"
    assert "  braking = RB (button 5)" in said
    assert m.joystick_name == "Test pad"
    reader.mapping = m
    js.frames += [([0.5, 0.0, -1.0, 0.0, 0.0, 0.0], set()), ([0.0] * 6, {8})]
    out = io.StringIO()
    n = live(reader, seconds=0, rate=2, out=out, sleep=lambda s: None)     # runs until quit
    lines = out.getvalue().splitlines()
    assert n == len(lines) == 2
    assert lines[0].startswith("axes 0:+0.50") and "steering  +45.7 throttle +29.4" in lines[0]
    assert "buttons down 8" in lines[1]
    line = format_state(reader.poll())
    assert line.startswith("axes 0:+0.00 1:+0.00") and "buttons down 8" in line


def test_gamepad_test_without_a_pad_is_a_one_line_error(tmp_path):
    env = dict(__import__("os").environ, E2E_COURSE_GAMEPAD=str(tmp_path / "pad.json"))
    r = subprocess.run([sys.executable, "-m", "e2e_course", "gamepad-test", "--seconds", "0.1"],
                       capture_output=True, text=True, env=env, timeout=120)
    if "controllers: none" not in r.stdout:
        pytest.skip("a game controller is connected to this machine")
    assert r.returncode == 2
    assert "gamepad-test: error: no game controller found" in r.stderr



class _FakeVX360:
    """Records the vgamepad.VX360Gamepad calls the adapter makes."""

    def __init__(self):
        self.calls = []

    def left_joystick(self, x_value, y_value):
        self.calls.append(("left_joystick", x_value, y_value))

    def left_trigger(self, value):
        self.calls.append(("left_trigger", value))

    def right_trigger(self, value):
        self.calls.append(("right_trigger", value))

    def update(self):
        self.calls.append(("update",))


class _FakeVJoy:
    def __init__(self):
        self.axes = {}

    def set_axis(self, axis, value):
        self.axes[axis] = value


def test_device_adapters_call_the_libraries_with_the_mapped_values():
    x = object.__new__(XboxVirtualPad)
    x.pad = _FakeVX360()
    x.send(Controls(-50, -30))
    assert x.pad.calls == [("left_joystick", -16384, 0), ("left_trigger", 128), ("right_trigger", 0), ("update",)]
    v = object.__new__(VJoyVirtualPad)
    v.dev, v.axes = _FakeVJoy(), (0x30, 0x32, 0x35)
    v.send(FULL_BRAKE)
    assert v.dev.axes == {0x30: 0x4000, 0x32: 0x1, 0x35: 0x8000}
    v.close()                                   # vJoy keeps values: leave nothing pressed
    assert v.dev.axes == {0x30: 0x4000, 0x32: 0x1, 0x35: 0x1}
