"""Takeover recording (human-gated DAgger): a person (scripted keys, a scripted pad, or the expert
standing in) takes over from the model; only the takeover frames and the person's controls are
recorded, tagged 'takeover'. Headless on highway-env; the game through its fakes."""
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from e2e_course.drive.backends import make_backend
from e2e_course.drive.backends.gta import GTABackend, GTAConfig, GTAHooks
from e2e_course.learn.checkpoint import make_meta, save_checkpoint
from e2e_course.cli import main
from e2e_course.controls import Controls
from e2e_course.data.dataset import open_dataset
from e2e_course.drive.drivers.base import ConstantDriver
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.drivers.gamepad import GamepadDriver
from e2e_course.drive.drivers.keyboard import KeyboardDriver
from e2e_course.drive.drivers.supervised import ExpertTakeover, InputTakeover, SupervisedDriver
from e2e_course.gta.fakes import ScriptedJoystick, SyntheticCapture, pad_frame
from e2e_course.gta.gamepad import GamepadReader, PadMapping
from e2e_course.gta.vpad import MemoryVirtualPad, SafePad
from e2e_course.drive.loop import Observer, run_episode
from e2e_course.learn.models import PilotNet
from e2e_course.data.preprocess import default_config
from e2e_course.record.human import TakeoverRecorder, record_human


class Steps(Observer):
    """What the loop did each step: the driver's strategy, the controls, the frame, the status."""

    def __init__(self):
        self.rows = []

    def step(self, obs, decision, next_obs):
        self.rows.append((decision.strategy, decision.controls, obs.frame.copy(), obs.status))

    def takeover_steps(self):
        return [i for i, r in enumerate(self.rows) if r[0] == "takeover"]


@pytest.fixture(scope="module")
def highway():
    b = make_backend("highway")
    yield b
    b.close()


def test_scripted_keyboard_takeover_records_only_the_takeover(tmp_path, highway):
    script = [[]] * 10 + [[("down", "left")]] + [[]] * 4 + [[("up", "left")]] + [[]] * 40
    person = KeyboardDriver(events=script, realtime=False)
    driver = SupervisedDriver(ConstantDriver(0, 23), person, InputTakeover(idle_seconds=1.0))
    steps, rec = Steps(), TakeoverRecorder(tmp_path / "t", highway, {"supervisor": "keyboard"})
    run_episode(highway, driver, [steps, rec], seed=5, max_steps=50)
    rec.close()
    taken = steps.takeover_steps()
    # the key goes down at step 10, up at 15; one second (15 steps) without a key hands back
    assert taken == list(range(10, 30)) and driver.takeovers == 1 and driver.takeover_steps == 20
    assert all(r[1] == Controls(0, 23) for i, r in enumerate(steps.rows) if i not in taken)   # the model
    ds = open_dataset(tmp_path / "t")
    assert len(ds) == 20 and set(ds.strategies) == {"takeover"}
    assert ds.meta["step"].tolist() == taken
    person_controls = np.array([[steps.rows[i][1].steering, steps.rows[i][1].throttle] for i in taken], np.float32)
    np.testing.assert_array_equal(ds.controls, person_controls)
    assert ds.controls[0, 0] == pytest.approx(-40 / 15) and ds.controls[4, 0] == pytest.approx(-200 / 15)
    for j, i in enumerate(taken):
        np.testing.assert_array_equal(ds.frame(j), steps.rows[i][2])
    s = ds.manifest["settings"]
    assert (s["driver"], s["labels"], s["label_mode"]) == ("supervised", "human", "human takeover")
    assert s["view"] == "dashcam"
    assert s["takeovers"] == {"supervisor": "keyboard"}


def test_expert_stands_in_for_the_person(tmp_path, highway):
    rule = ExpertTakeover()
    driver = SupervisedDriver(ConstantDriver(0, 23), ExpertDriver(mix="100,0,0", seed=0), rule)
    steps, rec = Steps(), TakeoverRecorder(tmp_path / "e", highway)
    summary = run_episode(highway, driver, [steps, rec], seed=3, duration=20.0)
    rec.close()
    taken = steps.takeover_steps()
    assert driver.takeovers >= 1 and summary.lane_departures == 0 and summary.collisions == 0
    starts = [i for i in taken if i - 1 not in taken]
    ends = [i for i in taken if i + 1 not in taken and i + 1 < len(steps.rows)]
    for i in starts:                 # the constant driver drifted past 1 m (or closed in) before each takeover
        st = steps.rows[i][3]
        assert abs(st.lateral_offset) > rule.max_offset or rule.time_to_collision(st) < rule.min_ttc
    for i in ends:                   # handed back centred and steady
        st = steps.rows[i][3]
        assert abs(st.lateral_offset) < rule.centred and abs(st.heading_error) < rule.max_heading
    ds = open_dataset(tmp_path / "e")
    assert len(ds) == len(taken) and set(ds.strategies) == {"takeover"} and ds.meta["step"].tolist() == taken


def test_rules_refuse_what_they_cannot_read():
    with pytest.raises(TypeError, match="input_active"):
        InputTakeover().update(False, None, ConstantDriver(), None)
    with pytest.raises(ValueError, match="lane state"):
        ExpertTakeover().danger(SimpleNamespace(lateral_offset=None))
    with pytest.raises(ValueError, match="never hands back"):
        ExpertTakeover(max_offset=0.5, centred=0.6)
    closing = SimpleNamespace(front_gap=20.0, front_speed=20.0, speed=30.0, lateral_offset=0.0)
    assert ExpertTakeover().time_to_collision(closing) == 2.0 and ExpertTakeover().danger(closing)


def test_takeovers_append_to_the_training_dataset(tmp_path, highway):
    record_human(highway, tmp_path / "d", driver=KeyboardDriver(events=[[("down", "1")]] + [[]] * 5
                                                                 + [[("down", "escape")]], realtime=False), seeds=[1])
    script = [[]] * 3 + [[("down", "right")]] + [[]] * 2 + [[("up", "right")]] + [[]] * 30
    driver = SupervisedDriver(ConstantDriver(0, 23), KeyboardDriver(events=script, realtime=False))
    rec = TakeoverRecorder(tmp_path / "d", highway, {"supervisor": "keyboard"})
    run_episode(highway, driver, [rec], seed=2, episode=rec.next_episode, max_steps=30)
    rec.close()
    ds = open_dataset(tmp_path / "d")
    assert ds.manifest["counts"]["per_strategy"] == {"lane_center": 6, "takeover": driver.takeover_steps}
    assert ds.manifest["settings"]["driver"] == "keyboard"           # the dataset keeps its own settings
    assert ds.manifest["settings"]["takeovers"] == {"supervisor": "keyboard"}
    assert [e["episode"] for e in ds.manifest["episodes"]] == [0, 1]


def test_a_takeover_folder_aggregates_with_the_training_data(tmp_path, highway):
    """Kept apart, the takeovers are read together with the demonstrations (train --data A --data B)."""
    keys = [[("down", "1")]] + [[]] * 5 + [[("down", "escape")]]
    record_human(highway, tmp_path / "demo", driver=KeyboardDriver(events=keys, realtime=False), seeds=[1])
    script = [[]] * 2 + [[("down", "left")]] + [[("up", "left")]] + [[]] * 30
    driver = SupervisedDriver(ConstantDriver(0, 23), KeyboardDriver(events=script, realtime=False))
    rec = TakeoverRecorder(tmp_path / "takeovers", highway)
    run_episode(highway, driver, [rec], seed=2, max_steps=25)
    rec.close()
    both = open_dataset([tmp_path / "demo", tmp_path / "takeovers"])
    assert both.manifest["counts"]["per_strategy"] == {"lane_center": 6, "takeover": driver.takeover_steps}
    assert len(set(both.episodes.tolist())) == 2                   # the split by episode keeps them apart


def test_no_takeover_leaves_no_folder(tmp_path, highway):
    driver = SupervisedDriver(ConstantDriver(0, 23), KeyboardDriver(events=[], realtime=False))
    rec = TakeoverRecorder(tmp_path / "none", highway)
    run_episode(highway, driver, [rec], seed=2, max_steps=5)
    rec.close()
    assert not (tmp_path / "none").exists()


def test_pad_takeover_in_the_game_is_relayed_and_recorded(tmp_path):
    """In the game the supervised driver, not the backend, hands control over, so the loop goes on and
    records what the person does; the virtual pad gets the person's controls meanwhile."""
    frames = ([pad_frame()] * 4 + [pad_frame(-0.8, lt=0.6)] + [pad_frame(-0.5, rt=0.5)] * 2 + [pad_frame()] * 30)
    js = ScriptedJoystick(frames)
    reader = GamepadReader(PadMapping(), joystick=js, pump=js.advance)
    vpad = MemoryVirtualPad()
    game = GTABackend(GTAConfig(supervise=False, fps=10, wait_for_start=False, supervisor_key=None),
                      capture=SyntheticCapture(), vpad=SafePad(vpad, watchdog=False), human=reader,
                      hooks=GTAHooks(sleep=lambda s: None))
    driver = SupervisedDriver(ConstantDriver(10, 20), GamepadDriver(reader, say=None), InputTakeover(idle_seconds=0.0))
    steps, rec = Steps(), TakeoverRecorder(tmp_path / "g", game)
    with game:
        run_episode(game, driver, [steps, rec], max_steps=12)
    rec.close()
    assert steps.takeover_steps() == [4, 5, 6] and game.interventions == 0
    ds = open_dataset(tmp_path / "g")
    assert set(ds.strategies) == {"takeover"} and len(ds) == 3
    sent = [c for _, c in vpad.sent]
    person = [steps.rows[i][1] for i in (4, 5, 6)]
    assert person[0].steering < -70 and all(c in sent for c in person) and sent.count(Controls(10, 20)) == 9
    np.testing.assert_allclose(ds.controls, [[c.steering, c.throttle] for c in person], rtol=1e-6)
    assert [int(ds.frame(i)[0, 0, 0]) for i in range(3)] == [4, 5, 6]       # the grabs the person saw
    assert ds.manifest["settings"]["capture"]["size"] == [160, 90]


def test_drive_command_records_takeovers_with_the_expert(tmp_path, capsys):
    torch.manual_seed(0)
    model = PilotNet()
    ckpt = tmp_path / "m.pt"
    save_checkpoint(ckpt, model, make_meta(model, default_config((88, 200, 3), "dashcam").to_dict(), "abc", 1, 0.1,
                                           frame_shape=[88, 200, 3], backend="highway", view="dashcam"))
    out = tmp_path / "takeovers"
    args = ["drive", "--checkpoint", str(ckpt), "--preset", "quick", "--duration", "12", "--supervisor", "expert",
            "--record-takeovers", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    ds = open_dataset(out)
    assert len(ds) > 0 and set(ds.strategies) == {"takeover"} and ds.manifest["seeds"] == [20_000]
    assert f"{len(ds)} frames recorded into {out}" in printed and "takeovers:" in printed
    assert "hands back within 0.3 m" in ds.manifest["settings"]["takeovers"]["rule"]
    assert main(args) == 0                                 # again: a new episode, the next seed
    assert open_dataset(out).manifest["seeds"] == [20_000, 20_001]
    assert main(["drive", "--checkpoint", str(ckpt), "--backend", "gta", "--supervisor", "expert",
                 "--record-takeovers", str(out)]) == 2
    assert "--supervisor expert cannot watch the game" in capsys.readouterr().err
