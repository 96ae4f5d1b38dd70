"""Keyboard driving (e2e_course.drive.drivers.keyboard): the smoother's known answers, the driver on
scripted key events, and the real pygame window on SDL's offscreen video driver."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from e2e_course.controls import NEUTRAL
from e2e_course.drive.drivers.keyboard import (
    KeyboardDriver,
    KeyEvent,
    KeySmoother,
    ScriptedKeys,
)

HZ = 15.0
DT = 1.0 / HZ
OBS = SimpleNamespace(frame=np.zeros((66, 232, 3), np.uint8))


class Backend:
    name, fps, paced, frame_shape = "highway", HZ, True, (66, 232, 3)


def hold(smoother, keys, seconds):
    c = None
    for _ in range(round(seconds * HZ)):
        c = smoother.update(keys, DT)
    return c


def drive(driver, steps, backend=None):
    driver.reset(seed=0, backend=backend or Backend())
    return [driver.act(OBS) for _ in range(steps)]


# -- the smoother ----------------------------------------------------------------------------
def test_hold_right_half_a_second_ramps_at_the_steer_rate():
    k = KeySmoother()
    c = hold(k, {"right"}, 0.5)
    assert c.steering == pytest.approx(k.steer_rate * 0.5, abs=k.steer_rate * DT)    # within one step
    assert c.steering == pytest.approx(k.steer_rate * round(0.5 * HZ) * DT)
    assert hold(k, {"right"}, 0.5).steering == pytest.approx(k.steer_rate * round(0.5 * HZ) * 2 * DT)


def test_release_centres_within_the_centring_time():
    k = KeySmoother()
    s = hold(k, {"right"}, 1.0).steering
    steps = math.ceil(s / k.centre_rate * HZ)
    values = [k.update(set(), DT).steering for _ in range(steps)]
    assert all(a > b for a, b in zip(values, values[1:])) and values[-2] > 0
    assert values[-1] == 0.0 and k.update(set(), DT).steering == 0.0


def test_a_tap_is_a_small_analogue_steer():
    k = KeySmoother()
    tap = k.update({"left"}, DT)
    assert tap.steering == pytest.approx(-k.steer_rate * DT) and -5 < tap.steering < 0
    assert k.update(set(), DT).steering == 0.0


def test_counter_steer_centres_first_and_both_sides_centre():
    k = KeySmoother()
    s = hold(k, {"right"}, 1.0).steering
    assert k.update({"left"}, DT).steering == pytest.approx(s - k.centre_rate * DT)
    k2 = KeySmoother()
    hold(k2, {"right"}, 1.0)
    assert k2.update({"left", "right"}, DT).steering == pytest.approx(s - k2.centre_rate * DT)


def test_throttle_ramps_and_settles_back_to_cruise():
    k = KeySmoother()
    assert k.update(set(), DT).throttle == k.cruise                # starts at cruise: the car is moving
    assert k.update({"throttle"}, DT).throttle == pytest.approx(k.cruise + k.throttle_rate * DT)
    assert hold(k, {"throttle"}, 2.0).throttle == 60.0
    assert hold(k, set(), 1.0).throttle == k.cruise
    coast = KeySmoother(cruise=0.0)
    assert coast.update(set(), DT).throttle == 0.0 and hold(coast, {"throttle"}, 1.0).throttle == pytest.approx(40.0)
    assert hold(coast, set(), 1.0).throttle == 0.0


def test_brake_wins_over_throttle_and_ramps_to_minus_60():
    k = KeySmoother()
    first = k.update({"throttle", "brake"}, DT)
    assert first.throttle == pytest.approx(k.cruise - k.brake_rate * DT)
    c = hold(k, {"throttle", "brake"}, 1.0)
    assert c.throttle == -60.0 and c.braking
    assert k.update({"throttle"}, DT).throttle == pytest.approx(-60 + k.release_rate * DT)   # brake springs back


@pytest.mark.parametrize("keys, steering, throttle", [
    ({"right", "throttle"}, 100.0, 60.0), ({"left", "brake"}, -100.0, -60.0)])
def test_bounds_hold(keys, steering, throttle):
    c = hold(KeySmoother(), keys, 10.0)
    assert (c.steering, c.throttle) == (steering, throttle)


def test_smoother_refuses_unknown_keys_and_bad_rates():
    with pytest.raises(ValueError, match="unknown keys"):
        KeySmoother().update({"up"}, DT)                      # logical names, not key names
    with pytest.raises(ValueError, match="dt"):
        KeySmoother().update(set(), -0.1)
    with pytest.raises(ValueError, match="steer_rate"):
        KeySmoother(steer_rate=0)
    with pytest.raises(ValueError, match="cruise"):
        KeySmoother(cruise=80)


# -- the driver on scripted events --------------------------------------------------------------
def test_scripted_keys_give_the_expected_controls_and_strategy_tags():
    r = 40.0 * DT
    script = [[("down", "right")], [("down", "2")], [], [("up", "right")], [("down", "w"), ("down", "0")],
              [("up", "w"), ("down", "a"), ("up", "a")], []]
    out = drive(KeyboardDriver(events=script, realtime=False), len(script))
    steering = [o.controls.steering for o in out]
    assert steering == pytest.approx([r, 2 * r, 3 * r, 3 * r - 120 * DT, 0.0, -r, 0.0])
    assert [o.controls.throttle for o in out] == pytest.approx([23, 23, 23, 23, 23 + 40 * DT, 23, 23])
    assert [o.strategy for o in out] == ["human", "recovery", "recovery", "recovery", "human", "human", "human"]
    assert not any(o.stop for o in out)


def test_arrows_and_wasd_are_the_same_keys():
    for left, throttle in (("left", "up"), ("a", "w")):
        out = drive(KeyboardDriver(events=[[("down", left), ("down", throttle)]], realtime=False), 1)
        assert out[0].controls.steering < 0 and out[0].controls.throttle > 23


def test_strategy_keys_1_2_3_0():
    script = [[("down", "1")], [("down", "2")], [("down", "3")], [("down", "0")]]
    out = drive(KeyboardDriver(events=script, realtime=False), 4)
    assert [o.strategy for o in out] == ["lane_center", "recovery", "braking", "human"]
    with pytest.raises(ValueError, match="strategy"):
        KeyboardDriver(events=[], strategy="model")


def test_escape_and_closing_the_window_stop():
    for ev in (("down", "escape"), ("quit", "")):
        out = drive(KeyboardDriver(events=[[("down", "right")], [ev]], realtime=False), 2)
        assert not out[0].stop and out[1].stop and out[1].controls == NEUTRAL and out[1].strategy == "human"


def test_space_pauses_and_resumes_where_it_was():
    slept = []
    events = ScriptedKeys([[("down", "w")], [("down", "space")], [], [("down", "3")], [("down", "space")], []])
    d = KeyboardDriver(events=events, realtime=False, sleep=slept.append)
    out = drive(d, 3)
    assert d.pauses == 1 and not d.paused and slept == [0.05] * 3 and events.polls == 6
    assert [o.controls.throttle for o in out] == pytest.approx([23 + 40 * DT, 23 + 80 * DT, 23 + 120 * DT])
    assert [o.strategy for o in out] == ["human", "braking", "braking"]     # set while paused
    assert not any(o.stop for o in out)


def test_keys_released_or_quit_while_paused():
    d = KeyboardDriver(events=[[("down", "d")], [("down", "space")], [("up", "d")], [("down", "space")]],
                       realtime=False, sleep=lambda s: None)
    out = drive(d, 2)
    assert out[1].controls.steering == 0.0           # 40/15 - 120/15, floored at the centre
    d = KeyboardDriver(events=[[("down", "space")], [], [("down", "escape")]], realtime=False, sleep=lambda s: None)
    assert drive(d, 1)[0].stop


def test_focus_lost_releases_the_keys():
    out = drive(KeyboardDriver(events=[[("down", "right")], [("blur", "")], []], realtime=False), 3)
    assert out[0].controls.steering > 0 and out[1].controls.steering == 0.0


def test_step_period_comes_from_the_backend():
    slow = Backend()
    slow.fps = 10.0
    out = drive(KeyboardDriver(events=[[("down", "right")]], realtime=False), 1, slow)
    assert out[0].controls.steering == pytest.approx(4.0)


def test_paces_to_real_time_unless_the_backend_does():
    slept = []
    d = KeyboardDriver(events=[], clock=lambda: 100.0, sleep=slept.append)
    drive(d, 1)                                   # Backend.paced is True: no sleeping
    assert slept == []
    unpaced = Backend()
    unpaced.paced = False
    drive(d, 2, unpaced)
    assert slept == pytest.approx([DT, 2 * DT])   # the frozen clock: each step waits for its slot


def test_reset_releases_keys_but_keeps_the_strategy():
    d = KeyboardDriver(events=[[("down", "right"), ("down", "2")]], realtime=False)
    assert drive(d, 1)[0].controls.steering > 0
    d.reset(backend=Backend())
    out = d.act(OBS)
    assert out.controls.steering == 0.0 and out.strategy == "recovery" and d.held == set()


def test_key_events_accept_pairs():
    assert ScriptedKeys([[("down", "Left")], ["quit"]])() == [KeyEvent("down", "left")]
    with pytest.raises(ValueError, match="kind"):
        ScriptedKeys([[("press", "a")]])


# -- the real window, headless ------------------------------------------------------------------
def test_real_window_on_the_offscreen_video_driver(monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")      # only pygame's own window, in this test
    if pygame.display.get_init() and pygame.display.get_driver() != "offscreen":
        pygame.display.quit()
    d = KeyboardDriver(realtime=False)
    d.reset(seed=0, backend=Backend())
    try:
        assert pygame.display.get_driver() == "offscreen"
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT))
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_UP))
        first = d.act(OBS)
        assert first.controls.steering == pytest.approx(40 * DT)
        assert first.controls.throttle == pytest.approx(23 + 40 * DT)
        assert pygame.display.get_surface().get_size() == (66 * 3, 232 * 3)     # rotated: the car points up
        assert "steering" in pygame.display.get_caption()[0] and "[human]" in pygame.display.get_caption()[0]
        pygame.event.post(pygame.event.Event(pygame.KEYUP, key=pygame.K_RIGHT))
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_3))
        second = d.act(OBS)
        assert second.controls.steering == 0.0 and second.strategy == "braking"
        assert second.controls.throttle == pytest.approx(23 + 80 * DT)       # up is still held
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE))
        assert d.act(OBS).stop
    finally:
        d.close()
    assert not pygame.display.get_init()


def test_input_active_while_a_driving_key_is_held_or_tapped():
    """What the supervised driver reads to hand control to the person (notebook 05)."""
    d = KeyboardDriver(events=[[], [("down", "left")], [], [("up", "left")], [("down", "a"), ("up", "a")], [],
                               [("down", "2")]], realtime=False)
    d.reset(seed=0, backend=Backend())
    active = []
    for _ in range(7):
        d.act(OBS)
        active.append(d.input_active())
    assert active == [False, True, True, False, True, False, False]     # a tag key is not driving
