"""Recording a person with the pad (fake screen + scripted pad) into a real dataset; model driving with
interventions through a memory virtual pad."""
import math

import numpy as np
import pytest

from e2e_course.drive.backends import make_backend
from e2e_course.drive.backends.gta import GTABackend, GTAConfig, GTAHooks
from e2e_course.controls import Controls
from e2e_course.data.dataset import FRAME_TAGS, open_dataset
from e2e_course.drive.drivers.base import ConstantDriver
from e2e_course.drive.drivers.gamepad import GamepadDriver
from e2e_course.gta.fakes import ScriptedJoystick, SyntheticCapture, pad_frame
from e2e_course.gta.gamepad import GamepadReader, PadMapping, axes_to_controls
from e2e_course.gta.keys import KeyPoller
from e2e_course.gta.vpad import SAFE, MemoryVirtualPad, SafePad
from e2e_course.drive.loop import Observer, run_episode
from e2e_course.record.human import record_human

MAPPING = PadMapping()            # Windows layout: LT axis 4, RT axis 5; pause 7, quit 6
PAUSE, QUIT = MAPPING.pause_button, MAPPING.quit_button


def reader_for(frames, mapping=MAPPING):
    js = ScriptedJoystick(frames)
    return GamepadReader(mapping, joystick=js, pump=js.advance)


def no_sleep(_):
    pass


def game(capture=None, vpad=None, human=None, key="auto"):
    hooks = GTAHooks(sleep=no_sleep, key=None if isinstance(key, str) or key is None else key)
    config = GTAConfig(fps=10, wait_for_start=False, supervisor_key=key if isinstance(key, str) or key is None else None)
    return GTABackend(config, capture=capture or SyntheticCapture(), vpad=vpad, human=human, hooks=hooks)


class Statuses(Observer):
    def __init__(self):
        self.seen = []

    def step(self, obs, decision, next_obs):
        self.seen.append((decision.controls, next_obs.status))


def test_pad_recording_writes_gta_dataset(tmp_path):
    steer = [-0.9, -0.3, 0.0, 0.2, 0.6, 1.0]
    frames = [pad_frame(s, rt=0.75, lt=0.25 * (i % 2)) for i, s in enumerate(steer)] + [pad_frame(buttons={QUIT})]
    summaries = record_human(game(), tmp_path / "gta", driver=GamepadDriver(reader_for(frames)))
    assert [s.ended_by for s in summaries] == ["driver"]
    ds = open_dataset(tmp_path / "gta")
    assert ds.manifest["backend"] == "gta"
    assert ds.manifest["settings"]["label_mode"] == "human pad"
    assert ds.manifest["counts"] == {"frames": 6, "per_strategy": {"human": 6}}
    assert ds.frame_shape == (90, 160, 3)
    assert len(ds) == 6
    expected = np.array([[c.steering, c.throttle] for c in (axes_to_controls(f[0], MAPPING) for f in frames[:6])],
                        np.float32)
    np.testing.assert_array_equal(ds.controls, expected)
    assert ds.controls[0, 0] == pytest.approx(-100 * (0.9 - 0.08) / 0.92)
    td = MAPPING.trigger_deadzone
    assert ds.controls[0, 1] == pytest.approx(60 * (0.75 - td) / (1 - td))
    assert ds.controls[1, 1] == pytest.approx(60 * ((0.75 - td) - (0.25 - td)) / (1 - td))
    # frame i is the screen grabbed before pad reading i (SyntheticCapture numbers its first row)
    assert [int(ds.frame(i)[0, 0, 0]) for i in range(6)] == [0, 1, 2, 3, 4, 5]
    meta = ds.meta
    assert set(meta["strategy"]) == {FRAME_TAGS.index("human")}
    assert np.isnan(meta["lateral_offset"]).all() and (meta["lane_index"] == -1).all()
    np.testing.assert_array_equal(meta["executed_steering"], ds.controls[:, 0])
    assert (np.diff(meta["time"]) > 0).all()


def test_pause_records_nothing_and_refreshes_the_stale_frame(tmp_path):
    frames = ([pad_frame(0.5, rt=0.9)] * 2 + [pad_frame(0.5, rt=0.9, buttons={PAUSE})]
              + [pad_frame(0.0)] * 3 + [pad_frame(0.0, buttons={PAUSE})] + [pad_frame(-0.5, rt=0.9)]
              + [pad_frame(buttons={QUIT})])
    capture = SyntheticCapture()
    backend = game(capture)
    real_observe = backend.observe
    backend.observe = lambda: (capture.grab(), real_observe())[1]     # the game goes on while paused
    driver = GamepadDriver(reader_for(frames), sleep=no_sleep)
    record_human(backend, tmp_path / "p", driver=driver)
    ds = open_dataset(tmp_path / "p")
    assert driver.pauses == 1
    assert len(ds) == 3            # 2 before the pause, then the resumed step; quit ends it
    # each observe grabs twice here (the game runs on); without the refresh the third row would be 5
    assert [int(ds.frame(i)[0, 0, 0]) for i in range(len(ds))] == [1, 3, 7]
    assert ds.controls[2, 0] == pytest.approx(-100 * 0.42 / 0.92)  # the pad state after resuming


def test_recording_resumes_into_same_dataset(tmp_path):
    for _ in range(2):
        frames = [pad_frame(0.1, rt=1.0)] * 3 + [pad_frame(buttons={QUIT})]
        record_human(game(), tmp_path / "r", driver=GamepadDriver(reader_for(frames)))
    ds = open_dataset(tmp_path / "r")
    assert len(ds) == 6 and [e["episode"] for e in ds.manifest["episodes"]] == [0, 1]


def test_make_backend_gta_with_injected_parts():
    b = make_backend("gta", config=GTAConfig(wait_for_start=False, fps=5, resize=(100, 33)),
                     capture=SyntheticCapture(66, 200))
    assert b.name == "gta" and b.fps == 5.0 and b.frame_shape == (33, 100, 3)
    obs = b.reset()
    assert obs.frame.shape == (33, 100, 3) and obs.frame.dtype == np.uint8
    s = obs.status
    assert (s.lateral_offset, s.heading_error, s.lane_index, s.lane_width) == (None, None, None, None)
    assert math.isnan(s.speed) and not s.collided and not s.out_of_lane
    b.close()


def test_model_driving_sends_controls_and_counts_takeover():
    pad = MemoryVirtualPad()
    human = ([pad_frame()] * 3                                 # the person watches
             + [pad_frame(-0.8, lt=1.0)]                       # grabs the pad: takeover
             + [pad_frame(-0.6, lt=0.5)]                       # drives (relayed)
             + [pad_frame(0.0, buttons={PAUSE})]               # hands back
             + [pad_frame()] * 20)
    backend = game(vpad=SafePad(pad, watchdog=False), human=reader_for(human), key=None)
    statuses = Statuses()
    model = ConstantDriver(steering=10, throttle=20)
    summary = run_episode(backend, model, [statuses], max_steps=6, on_failure="reset")
    assert summary.steps == 6 and summary.failures == summary.interventions == 1   # counted, not re-intervened
    flags = [s.intervention for _, s in statuses.seen]
    assert flags == [False, False, False, True, False, False]
    assert statuses.seen[3][1].extra["intervention_source"] == "takeover"
    assert backend.interventions == 1 and len(backend.intervention_times) == 1
    assert statuses.seen[-1][1].extra["interventions"] == 1
    sent = [c for _, c in pad.sent]
    relayed = axes_to_controls(pad_frame(-0.6, lt=0.5)[0], MAPPING)
    assert relayed in sent and sent.count(Controls(10, 20)) == 6
    i = sent.index(relayed)
    assert sent[i - 1] == axes_to_controls(pad_frame(-0.8, lt=1.0)[0], MAPPING)   # the person, not the model
    assert len(backend.latencies_ms) == 6 and min(backend.latencies_ms) >= 0
    backend.close()
    assert pad.sent[-1][1] == SAFE and pad.closed


def test_supervisor_key_intervention_and_quit_ends_episode():
    pad = MemoryVirtualPad()
    keys = iter([False, True, False, False, True] + [False] * 50)
    key = KeyPoller("F8", is_down=lambda: next(keys))
    human = [pad_frame()] * 5 + [pad_frame(buttons={QUIT})] + [pad_frame()] * 5
    backend = game(vpad=SafePad(pad, watchdog=False), human=reader_for(human), key=key)
    statuses = Statuses()
    summary = run_episode(backend, ConstantDriver(0, 10), [statuses], max_steps=50, on_failure="ignore")
    assert summary.interventions == 1
    sources = [s.extra["intervention_source"] for _, s in statuses.seen]
    assert sources[:2] == [None, "key"]            # F8 pressed on the 2nd step; F8 again handed back
    assert backend.interventions == 1
    assert summary.ended_by == "backend" and sources[-1] == "quit"
    assert pad.sent[-1][1] == SAFE                  # quitting leaves the car braking
    backend.close()


def test_human_pad_drives_highway_and_records(tmp_path):
    frames = [pad_frame(0.0, rt=0.4)] * 8 + [pad_frame(buttons={QUIT})]
    backend = make_backend("highway")
    driver = GamepadDriver(reader_for(frames), show=False, realtime=False)
    record_human(backend, tmp_path / "hw", driver=driver, seeds=[3])
    backend.close()
    ds = open_dataset(tmp_path / "hw")
    assert ds.manifest["backend"] == "highway" and len(ds) == 8
    assert ds.manifest["counts"]["per_strategy"] == {"human": 8}
    assert ds.controls[:, 1] == pytest.approx(np.full(8, 60 * (0.4 - 0.02) / 0.98))
    assert ds.meta["seed"].tolist() == [3] * 8
