"""SDL GameController reading with a fake controller (no real pad here), the joystick fallback,
strategy tags from pad buttons, the tag-button checks, and what gamepad-test says it uses."""
import io
import json
from types import SimpleNamespace

import pytest

from e2e_course.controls import NEUTRAL, Controls
from e2e_course.gta import gamepad as gp
from e2e_course.gta.fakes import ScriptedController, ScriptedJoystick, controller_frame, pad_frame
from e2e_course.gta.gamepad import (
    XBOX_BUTTONS,
    ControllerPad,
    GamepadError,
    GamepadReader,
    PadMapping,
    next_strategy,
)

SDL_A, SDL_B, SDL_X, SDL_BACK, SDL_START, SDL_LB = 0, 1, 2, 4, 6, 9


def controller_reader(frames, mapping=None):
    c = ScriptedController(frames)
    return GamepadReader(mapping or PadMapping.for_platform("linux"), controller=c, pump=c.advance), c


# -- the GameController mapping -------------------------------------------------------------------
def test_controller_axes_are_named_and_the_same_on_every_os():
    frames = [controller_frame(0.5, rt=1.0), controller_frame(-1.0, lt=1.0), ([-32768, 0, 0, 0, 0, 16384], set())]
    for platform in ("linux", "win32", "darwin"):          # the per-OS joystick table does not matter here
        r, _ = controller_reader(frames, PadMapping.for_platform(platform))
        assert r.api == "controller"
        assert (r.mapping.steering_axis, r.mapping.brake_axis, r.mapping.throttle_axis) == (0, 4, 5)
        assert r.mapping.trigger_rest == 0.0                 # GameController triggers rest at 0
        first = r.poll().controls
        assert first.steering == pytest.approx(100 * (0.5 - 0.08) / 0.92, abs=0.01)
        assert first.throttle == 60.0
        assert r.poll().controls == Controls(-100, -60)
        third = r.poll().controls                           # -32768 saturates; RT half
        assert third.steering == -100.0 and third.throttle == pytest.approx(60 * (0.5 - 0.02) / 0.98, abs=0.01)


def test_released_controller_triggers_read_released_at_once():
    r, _ = controller_reader([controller_frame()])         # no "0 until first touched" quirk to undo
    assert r.poll().controls == NEUTRAL


def test_controller_buttons_come_in_xbox_order():
    pad = ControllerPad(ScriptedController([((), {SDL_START, SDL_LB})]))
    pad.controller.advance()
    down = [XBOX_BUTTONS[i] for i in range(pad.get_numbuttons()) if pad.get_button(i)]
    assert down == ["LB", "Start"]                          # SDL numbers them 9 and 6; the mapping says 4 and 7
    assert pad.get_name() == "Xbox Series X Controller" and pad.get_numaxes() == 6


def test_controller_start_and_back_are_pause_and_quit():
    r, c = controller_reader([controller_frame(buttons={SDL_START}), controller_frame(buttons={SDL_BACK})])
    assert r.was_pressed(r.poll(), "pause") and r.was_pressed(r.poll(), "quit")
    r.close()
    assert c.closed


def test_describe_says_which_mapping():
    r, _ = controller_reader([controller_frame()])
    assert r.describe().startswith("SDL GameController mapping") and "A lane_center" in r.describe()
    js = ScriptedJoystick([pad_frame()])
    j = GamepadReader(PadMapping.for_platform("linux"), joystick=js, pump=js.advance)
    assert j.api == "joystick" and "LT axis 2, RT axis 5" in j.describe() and "--calibrate" in j.describe()


class FakeSDL:
    """Stands in for pygame._sdl2.controller: knows the pads in ``known``."""

    def __init__(self, known):
        self.known, self.opened = known, []

    def is_controller(self, i):
        return i in self.known

    def Controller(self, i):
        self.opened.append(i)
        return ScriptedController([controller_frame()], name="SDL pad")


@pytest.fixture
def two_pads(monkeypatch):
    monkeypatch.setattr(gp, "list_joysticks", lambda: [(0, "Xbox pad"), (1, "Odd wheel")])
    monkeypatch.setattr(gp, "open_joystick",
                        lambda mapping, index=None: ScriptedJoystick([pad_frame()], name=f"js{index}"))

    def use(known):
        sdl = FakeSDL(known)
        monkeypatch.setattr(gp, "_controller_module", lambda: sdl)
        return sdl
    return use


def test_open_pad_prefers_the_controller_api_and_falls_back(two_pads):
    sdl = two_pads({0})
    api, dev = gp.open_pad(PadMapping(), 0)
    assert api == "controller" and isinstance(dev, ControllerPad) and sdl.opened == [0]
    api, dev = gp.open_pad(PadMapping(), 1)                  # SDL does not know it: numbered axes
    assert api == "joystick" and dev.get_name() == "js1"
    api, _ = gp.open_pad(PadMapping(api="joystick"), 0)      # the saved mapping asks for joystick axes
    assert api == "joystick"
    with pytest.raises(GamepadError, match="api 'controller'.*'Odd wheel'.*calibrate"):
        gp.open_pad(PadMapping(api="controller"), 1)


def test_gamepad_test_prints_the_mapping_in_use(two_pads, capsys, tmp_path, monkeypatch):
    from e2e_course.commands import gamepad as cmd
    two_pads({0})
    monkeypatch.setattr(cmd, "list_joysticks", gp.list_joysticks)    # cmd may have bound the real one earlier
    pressed_quit = [controller_frame()] * 2 + [controller_frame(buttons={SDL_BACK})]
    monkeypatch.setattr(cmd, "GamepadReader", lambda mapping, index=None: GamepadReader(
        mapping, controller=ScriptedController(pressed_quit), pump=None))
    reader_frames = iter(range(100))
    monkeypatch.setattr(cmd, "live", lambda reader, seconds: next(reader_frames))
    args = SimpleNamespace(mapping=str(tmp_path / "none.json"), index=None, deadzone=None, api=None,
                           calibrate=False, seconds=0, save=str(tmp_path / "pad.json"))
    assert cmd.run(args) == 0
    out = capsys.readouterr().out
    assert "controllers: 0: Xbox pad, 1: Odd wheel" in out
    assert "with the SDL GameController mapping" in out
    saved = json.loads((tmp_path / "pad.json").read_text())
    own = PadMapping.for_platform()
    assert saved["api"] == "auto" and saved["brake_axis"] == own.brake_axis      # the file's own axes, kept


# -- strategy tags ---------------------------------------------------------------------------------
def test_tag_toggle_sets_and_clears():
    m = PadMapping()                                       # A lane_center, X recovery, B braking
    s = next_strategy("human", (), {2}, m)
    assert s == "recovery"
    assert next_strategy(s, (), set(), m) == "recovery"     # stays until pressed again
    assert next_strategy(s, (), {2}, m) == "human"          # the same button clears it
    assert next_strategy(s, (), {1}, m) == "braking"        # another button switches
    assert next_strategy("braking", (), {7}, m) == "braking"   # pause is not a tag


def test_tag_hold_mode():
    m = PadMapping(tag_mode="hold")
    held = (False,) * 11
    b = list(held)
    b[0] = True
    assert next_strategy("human", tuple(b), set(), m) == "lane_center"
    assert next_strategy("lane_center", held, set(), m) == "human"


def test_a_button_mapped_twice_is_refused_naming_both(tmp_path):
    with pytest.raises(GamepadError, match=r"Start \(button 7\) is mapped twice, as pause_button and as "
                                           r"tag_buttons\['braking'\]"):
        PadMapping(tag_buttons={"lane_center": 0, "recovery": 2, "braking": 7})
    with pytest.raises(GamepadError, match=r"A \(button 0\) is mapped twice.*lane_center.*recovery"):
        PadMapping(tag_buttons={"lane_center": 0, "recovery": 0})
    with pytest.raises(GamepadError, match=r"Back \(button 6\) is mapped twice, as quit_button and as intervene"):
        PadMapping(intervene_button=6)
    path = tmp_path / "pad.json"
    path.write_text(json.dumps({"tag_buttons": {"braking": 6}}))
    with pytest.raises(GamepadError, match=r"pad.json: .*mapped twice, as quit_button and as tag_buttons\['braking'\]"):
        PadMapping.load(path)
    with pytest.raises(GamepadError, match="unknown strategy.*'takeover'"):
        PadMapping(tag_buttons={"takeover": 3})
    with pytest.raises(GamepadError, match="tag_mode"):
        PadMapping(tag_mode="latch")
    assert PadMapping(tag_buttons={"lane_center": None, "recovery": 3}).tag_legend() == "Y recovery (toggle)"


def test_pad_driver_tags_frames_with_scripted_button_events():
    from e2e_course.drive.drivers.gamepad import GamepadDriver
    frames = ([controller_frame(0.2, rt=0.5)] * 2 + [controller_frame(0.2, rt=0.5, buttons={SDL_X})]
              + [controller_frame(0.2, rt=0.5)] * 2 + [controller_frame(buttons={SDL_B})]
              + [controller_frame(buttons={SDL_B})] + [controller_frame()] + [controller_frame(buttons={SDL_B})]
              + [controller_frame()])
    r, _ = controller_reader(frames)
    said = []
    d = GamepadDriver(r, show=False, realtime=False, say=said.append)
    d.reset(backend=SimpleNamespace(name="gta", paced=True, fps=10))
    obs = SimpleNamespace(frame=None)
    tags = [d.act(obs).strategy for _ in frames]
    assert tags == ["human", "human", "recovery", "recovery", "recovery", "braking", "braking", "braking",
                    "human", "human"]                      # B held is one press; B again clears
    assert said == ["strategy tags: A lane_center, X recovery, B braking (toggle); untagged frames are 'human'",
                    "strategy: recovery", "strategy: braking", "strategy: human"]


def test_pad_driver_input_active_past_the_deadzone():
    from e2e_course.drive.drivers.gamepad import GamepadDriver
    r, _ = controller_reader([controller_frame(0.3), controller_frame(0.5), controller_frame(lt=0.6)])
    d = GamepadDriver(r, show=False, realtime=False, say=None)
    d.reset(backend=SimpleNamespace(name="gta", paced=True, fps=10))
    active = []
    for _ in range(3):
        d.act(SimpleNamespace(frame=None))
        active.append(d.input_active())
    assert active == [False, True, True]      # 0.3 raw is 0.24 after the stick deadzone: below 30 %


def test_calibration_through_the_controller_keeps_its_api():
    from e2e_course.commands.gamepad import run_calibration
    frames = []
    for f in (controller_frame(1.0), controller_frame(rt=1.0), controller_frame(lt=1.0), controller_frame()):
        frames += [f] * 2
    for b in (SDL_START, SDL_BACK, SDL_A, SDL_X, SDL_B):
        frames += [controller_frame(), controller_frame(buttons={b})]
    r, _ = controller_reader(frames)
    m = run_calibration(r, confirm=lambda s: None, sleep=lambda s: None, say=lambda s: None)
    assert m.api == "controller" and (m.steering_axis, m.brake_axis, m.throttle_axis, m.trigger_rest) == (0, 4, 5, 0.0)
    assert (m.pause_button, m.quit_button, m.tag_buttons) == (7, 6, {"lane_center": 0, "recovery": 2, "braking": 1})


def test_live_view_reads_the_controller():
    from e2e_course.commands.gamepad import live
    r, _ = controller_reader([controller_frame(0.5, rt=0.5), controller_frame(buttons={SDL_BACK})])
    out = io.StringIO()
    assert live(r, seconds=0, rate=2, out=out, sleep=lambda s: None) == 2
    assert "steering  +45.7 throttle +29.4" in out.getvalue().splitlines()[0]
