"""Recording a person: the keyboard on highway-env with scripted key events (headless), strategy tags
from keys and pad buttons in the dataset, the manifest's settings, record-human on the command line,
and folders of another kind refused before anything is recorded."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

from e2e_course.drive.backends import make_backend
from e2e_course.drive.backends.gta import GTABackend, GTAConfig, GTAHooks
from e2e_course.data.balance import dataset_balance_report
from e2e_course.cli import main
from e2e_course.commands import record_human as cmd
from e2e_course.data.dataset import DatasetError, open_dataset
from e2e_course.data.summary import dataset_info
from e2e_course.drive.drivers.gamepad import GamepadDriver
from e2e_course.drive.drivers.keyboard import KeyboardDriver, KeySmoother
from e2e_course.evaluation.metrics import propose_mix
from e2e_course.gta.fakes import ScriptedJoystick, SyntheticCapture, pad_frame
from e2e_course.gta.gamepad import GamepadReader, PadMapping
from e2e_course.record.human import check_folder, record_human, recorded_mix

A, B, X, QUIT = 0, 1, 2, 6


def key_script():
    """15 steps lane_center (1), right held 5 steps as recovery (2), braking (3) with the brake, then Esc."""
    script = [[("down", "1")]] + [[]] * 14
    script += [[("down", "2"), ("down", "right")]] + [[]] * 4 + [[("up", "right")]] + [[]] * 4
    script += [[("down", "3"), ("down", "down")]] + [[]] * 9 + [[("up", "down"), ("down", "escape")]]
    return script


def expected_controls(script, fps=15.0):
    """What the smoother gives for the script's held keys (the driver's arithmetic, restated)."""
    from e2e_course.drive.drivers.keyboard import KEYMAP
    k, held, out = KeySmoother(), set(), []
    for batch in script:
        if ("down", "escape") in batch:
            break
        tapped = set()
        for kind, key in batch:
            if key in KEYMAP:
                (held.add if kind == "down" else held.discard)(KEYMAP[key])
                if kind == "down":
                    tapped.add(KEYMAP[key])
        c = k.update(held | tapped, 1.0 / fps)
        out.append((c.steering, c.throttle))
    return np.array(out, np.float32)


@pytest.fixture(scope="module")
def highway():
    b = make_backend("highway")
    yield b
    b.close()


def test_keyboard_recording_on_highway_stores_tags_and_settings(tmp_path, highway):
    script = key_script()
    record_human(highway, tmp_path / "kb", driver=KeyboardDriver(events=script, realtime=False), seeds=[3])
    ds = open_dataset(tmp_path / "kb")
    assert len(ds) == 35
    assert ds.manifest["counts"]["per_strategy"] == {"lane_center": 15, "recovery": 10, "braking": 10}
    assert ds.strategies[:15].tolist() == ["lane_center"] * 15 and ds.strategies[-1] == "braking"
    np.testing.assert_allclose(ds.controls, expected_controls(script), atol=1e-4)
    assert ds.controls[15:20, 0].tolist() == pytest.approx([40 / 15 * i for i in range(1, 6)], abs=1e-4)
    assert ds.controls[-1, 1] < 0                          # braking frames brake
    s = ds.manifest["settings"]
    assert (s["driver"], s["labels"], s["label_mode"], s["view"]) == ("keyboard", "human", "human keyboard", "dashcam")
    assert s["strategy_tags"] == "1 lane_center, 2 recovery, 3 braking, 0 human"
    assert ds.meta["seed"].tolist() == [3] * 35 and ds.meta["step"].tolist() == list(range(35))


def test_the_paper_method_runs_on_human_recordings(tmp_path, highway):
    record_human(highway, tmp_path / "kb", driver=KeyboardDriver(events=key_script(), realtime=False), seeds=[3])
    ds = open_dataset(tmp_path / "kb")
    mix = recorded_mix(ds)
    assert mix == pytest.approx({"lane_center": 100 * 15 / 35, "recovery": 100 * 10 / 35, "braking": 100 * 10 / 35})
    new, why = propose_mix({"lane_departures": 3, "collisions": 0}, mix)
    assert new["recovery"] == pytest.approx(mix["recovery"] + 10) and "recovery" in why
    report = dataset_balance_report(ds)
    assert "lane_center" in report and "braking" in report
    info = dataset_info(tmp_path / "kb").splitlines()
    assert [line.split()[:2] for line in info if line.strip().startswith(("lane_center", "recovery", "braking"))][:3] \
        == [["braking", "10"], ["lane_center", "15"], ["recovery", "10"]]


def test_untagged_recording_has_no_mix(tmp_path, highway):
    record_human(highway, tmp_path / "u", driver=KeyboardDriver(events=[[]] * 3 + [[("down", "escape")]],
                                                                 realtime=False), seeds=[1])
    with pytest.raises(DatasetError, match="no frame is tagged.*1/2/3"):
        recorded_mix(open_dataset(tmp_path / "u"))


def test_record_human_command_defaults_to_the_keyboard_on_highway(tmp_path, monkeypatch, capsys):
    made = []

    def scripted(kind, mapping_path=None):
        made.append(kind)
        return KeyboardDriver(events=key_script(), realtime=False)
    monkeypatch.setattr(cmd, "make_driver", scripted)
    out = tmp_path / "me"
    assert main(["record-human", "--out", str(out), "--seed", "7", "--view", "heading"]) == 0
    assert made == ["keyboard"]
    ds = open_dataset(out)
    assert len(ds) == 35 and ds.manifest["backend"] == "highway" and ds.frame_shape == (66, 232, 3)
    assert ds.manifest["settings"]["view"] == "heading" and ds.manifest["seeds"] == [7]
    printed = capsys.readouterr().out
    assert "1/2/3" in printed and "recorded 35 frames in 1 episode(s)" in printed
    # the old name still works and resumes the same dataset; another view is refused, nothing lost
    assert main(["record-pad", "--out", str(out), "--seed", "8", "--view", "heading"]) == 0
    assert len(open_dataset(out)) == 70
    before = (out / "manifest.json").read_text()
    assert main(["record-human", "--out", str(out), "--view", "dashcam"]) == 2
    assert "was recorded with --view heading, this recording uses --view dashcam" in capsys.readouterr().err
    assert (out / "manifest.json").read_text() == before


def test_record_human_command_errors_are_one_line(tmp_path, capsys):
    assert main(["record-human", "--backend", "gta", "--driver", "keyboard", "--out", str(tmp_path / "g")]) == 2
    assert "--driver keyboard reads keys from its own window" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:          # checked while parsing: before a window or pad opens
        main(["record-human", "--backend", "gta", "--resize", "320by180", "--out", str(tmp_path / "g")])
    assert exit_.value.code == 2
    assert "argument --resize: wants WIDTHxHEIGHT, e.g. 320x180, got '320by180'" in capsys.readouterr().err
    assert not (tmp_path / "g").exists()


def test_quitting_before_the_first_frame_leaves_no_folder(tmp_path, highway):
    record_human(highway, tmp_path / "q", driver=KeyboardDriver(events=[[("down", "escape")]], realtime=False))
    assert not (tmp_path / "q").exists()
    record_human(highway, tmp_path / "q", driver=KeyboardDriver(events=[[], [("down", "escape")]], realtime=False))
    assert len(open_dataset(tmp_path / "q")) == 1


# -- the game ------------------------------------------------------------------------------------------
def game(shape=(90, 160), resize=None, human=None):
    return GTABackend(GTAConfig(fps=10, wait_for_start=False, resize=resize), capture=SyntheticCapture(*shape),
                      human=human, hooks=GTAHooks(sleep=lambda s: None))


def pad(frames):
    js = ScriptedJoystick(frames)
    return GamepadReader(PadMapping(), joystick=js, pump=js.advance)


def test_pad_tags_in_a_gta_recording_and_the_capture_settings(tmp_path):
    frames = ([pad_frame(0.1, rt=0.5)] * 3 + [pad_frame(0.1, rt=0.5, buttons={A})] + [pad_frame(0.1, rt=0.5)] * 3
              + [pad_frame(-0.6, rt=0.3, buttons={X})] + [pad_frame(-0.6)] * 2 + [pad_frame(lt=0.8, buttons={B})]
              + [pad_frame(lt=0.8)] + [pad_frame(buttons={QUIT})])
    said = []
    driver = GamepadDriver(pad(frames), say=said.append)
    record_human(game(resize=(80, 45)), tmp_path / "g", driver=driver)
    ds = open_dataset(tmp_path / "g")
    assert ds.strategies.tolist() == (["human"] * 3 + ["lane_center"] * 4 + ["recovery"] * 3 + ["braking"] * 2)
    assert said[1:] == ["strategy: lane_center", "strategy: recovery", "strategy: braking"]
    s = ds.manifest["settings"]
    assert (s["driver"], s["labels"], s["label_mode"], s["pad_api"]) == ("gamepad", "human", "human pad", "joystick")
    assert s["strategy_tags"] == "A lane_center, X recovery, B braking (toggle)"
    assert s["capture"] == {"window": None, "region": None, "grabbed": None, "size": [160, 90], "resize": [80, 45],
                            "fps": 10.0}
    assert recorded_mix(ds) == pytest.approx({"lane_center": 400 / 9, "recovery": 300 / 9, "braking": 200 / 9})


def test_gta_folder_of_another_frame_size_is_refused_naming_resize(tmp_path):
    stop = [pad_frame()] * 2 + [pad_frame(buttons={QUIT})]
    record_human(game(resize=(80, 45)), tmp_path / "g", driver=GamepadDriver(pad(stop), say=None))
    def state():
        root = tmp_path / "g"
        return sorted(p.name for p in (root / "shards").iterdir()), (root / "manifest.json").read_text()
    before = state()
    with pytest.raises(DatasetError, match=r"holds frames of 80x45 .* makes 160x90; pass --resize 80x45"):
        record_human(game(), tmp_path / "g", driver=GamepadDriver(pad(stop), say=None))
    assert state() == before and len(open_dataset(tmp_path / "g")) == 2
    other = SimpleNamespace(name="highway", frame_shape=(45, 80, 3))
    with pytest.raises(DatasetError, match=r"holds a 'gta' recording, this one is 'highway' \(--backend\)"):
        check_folder(tmp_path / "g", other)


def test_record_human_help_lists_the_new_options(capsys):
    with pytest.raises(SystemExit):
        main(["record-human", "--help"])
    text = capsys.readouterr().out
    for option in ("--driver", "--view", "--region", "--resize", "--window", "--seed"):
        assert option in text
    assert json.dumps(cmd.capture_target(None, None)) == '{"window": "Grand Theft Auto V", "region": null}'
    assert cmd.capture_target("GTA", [0, 100, 701, 141]) == {"window": "GTA", "region": (0, 100, 701, 141)}
