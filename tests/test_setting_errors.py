"""Every setting the lighting, the augmenter, the drivers and the game backend refuse is a one-line
CourseError naming the setting (once bare ValueErrors: a traceback at the command line)."""
import pytest
import torch

from e2e_course.controls import NEUTRAL
from e2e_course.data.augment import Augmenter, darken
from e2e_course.drive.backends.gta import GTABackend, GTAConfig, GTAHooks
from e2e_course.drive.drivers.dagger import DaggerDriver
from e2e_course.drive.drivers.model import ModelDriver
from e2e_course.errors import CourseError
from e2e_course.gta.fakes import SyntheticCapture
from e2e_course.gta.keys import KeyPoller
from e2e_course.gta.vpad import MemoryVirtualPad, SafePad
from e2e_course.learn.models import build_model
from e2e_course.sim.dashcam import DashcamRenderer, Lighting

META = {"preprocess": {}, "model_kind": "pilotnet"}

SITES = [
    ("time_of_day", lambda: Lighting(time_of_day="noon")),
    ("brightness", lambda: Lighting(brightness=3.0)),
    ("shadows", lambda: Lighting(shadows=1.5)),
    ("shadow_strength", lambda: Lighting(shadow_strength=-0.1)),
    ("shadow_spacing_m", lambda: Lighting(shadow_spacing_m=0.0)),
    ("shadow_length_m", lambda: Lighting(shadow_length_m=(5.0, 50.0))),
    ("shoulder_width_m", lambda: DashcamRenderer(shoulder_width_m=-1.0)),
    ("p_flip", lambda: Augmenter(p_flip=1.5)),
    ("p_darken", lambda: Augmenter(p_darken=-0.5)),
    ("p_shift", lambda: Augmenter(p_shift=2.0)),
    ("p_shadow", lambda: Augmenter(p_shadow=2.0)),
    ("darken_range", lambda: Augmenter(darken_range=(0.9, 0.4))),
    ("axis", lambda: Augmenter(axis=2)),
    ("shift_max_px", lambda: Augmenter(shift_max_px=-1)),
    ("shadow_strength", lambda: Augmenter(shadow_strength=1.5)),
    ("factor", lambda: darken(None, None, factor=5.0)),
    ("throttle_cap", lambda: ModelDriver(None, throttle_cap=1.5, model=build_model("pilotnet"), meta=META)),
    ("cpu_threads", lambda: ModelDriver(None, cpu_threads=-2, model=build_model("pilotnet"), meta=META)),
    ("beta", lambda: DaggerDriver(None, None, beta=1.5)),
    ("fps", lambda: GTAConfig(fps=0)),
    ("takeover_threshold", lambda: GTAConfig(takeover_threshold=0.0)),
    ("stall_seconds", lambda: GTAConfig(stall_seconds=-1)),
    ("brake_seconds", lambda: GTAConfig(brake_seconds=-1)),
    ("hold_on_close", lambda: GTAConfig(hold_on_close=float("nan"))),
    ("supervisor_key", lambda: GTAConfig(supervisor_key="F99")),
    ("--resize", lambda: GTAConfig(resize=(0, 10))),
    ("supervisor key", lambda: KeyPoller("F99", is_down=lambda: False)),
]


@pytest.mark.parametrize("setting,make", SITES, ids=[f"{s}-{i}" for i, (s, _) in enumerate(SITES)])
def test_a_bad_setting_is_a_one_line_course_error_naming_it(setting, make):
    with pytest.raises(CourseError) as info:
        make()
    message = str(info.value)
    assert setting in message and "\n" not in message, message
    assert isinstance(info.value, ValueError)          # callers that caught ValueError still do


def test_model_driver_sets_torch_threads_once_per_episode_not_per_step(monkeypatch):
    calls = []
    driver = ModelDriver(None, cpu_threads=1, model=build_model("pilotnet"),
                         meta={**META, "preprocess": {}})
    monkeypatch.setattr(torch, "set_num_threads", calls.append)
    frame = torch.zeros(88, 200, 3, dtype=torch.uint8).numpy()
    driver.reset()
    for _ in range(5):
        driver.predict(frame)
    assert calls == [1]


def test_a_missing_supervisor_key_is_said_once(capsys):
    pad = SafePad(MemoryVirtualPad(), watchdog=False)
    game = GTABackend(GTAConfig(wait_for_start=False, supervisor_key="auto"), capture=SyntheticCapture(), vpad=pad,
                      hooks=GTAHooks(sleep=lambda s: None, key=None))
    said = capsys.readouterr().out.splitlines()
    if game.key is not None:
        pytest.skip("this system reads a global supervisor key (Windows)")
    assert len(said) == 1 and "supervisor key F8 is off" in said[0] and "intervene button" in said[0]
    game.reset()
    game.step(NEUTRAL)
    game.close()
    assert "supervisor key" not in capsys.readouterr().out
    # recording (no virtual pad): nothing supervises, so nothing to say
    GTABackend(GTAConfig(wait_for_start=False), capture=SyntheticCapture()).close()
    assert capsys.readouterr().out == ""
