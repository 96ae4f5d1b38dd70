import math

import pytest

from e2e_course.controls import Controls, ControlsError
from e2e_course.sim.env import pedal_acceleration, throttle_for_acceleration
from e2e_course.presets import PresetError, get_preset


def test_normalised_round_trip():
    c = Controls(-50, 30)
    assert c.normalized() == (-0.5, 0.5)
    assert Controls.from_normalized(-0.5, 0.5) == c
    assert Controls(0, -60).braking and not Controls(0, 10).braking


@pytest.mark.parametrize("steer,thr,field", [(101, 0, "steering"), (0, -60.5, "throttle"),
                                             (math.nan, 0, "steering"), (0, math.inf, "throttle")])
def test_bad_values_are_rejected_with_the_field_named(steer, thr, field):
    with pytest.raises(ControlsError, match=field):
        Controls(steer, thr)


def test_clipping_saturates_but_nan_still_raises():
    assert Controls.clipped(150, -90) == Controls(100, -60)
    assert Controls.from_normalized(2.0, -2.0, clip=True) == Controls(100, -60)
    with pytest.raises(ControlsError):
        Controls.clipped(math.nan, 0)


def test_pedal_model_inverts_and_settles():
    for acc, v in [(1.0, 20.0), (-3.0, 25.0), (0.0, 25.0)]:
        assert pedal_acceleration(throttle_for_acceleration(acc, v), v) == pytest.approx(acc, abs=1e-9)
    # a steady 23 % pedal holds about 25 m/s, as documented in the backend
    assert abs(pedal_acceleration(23.0, 24.8)) < 0.05
    assert throttle_for_acceleration(-50.0, 10.0) == -60.0


def test_presets_by_name_and_environment(monkeypatch):
    assert get_preset("paper").train_frames == 70_000 and get_preset("paper").val_frames == 15_000
    assert get_preset("paper").epochs == 20 and get_preset("paper").batch_size == 128
    monkeypatch.setenv("E2E_COURSE_PRESET", "quick")
    assert get_preset().name == "quick"
    assert get_preset(epochs=5).epochs == 5
    monkeypatch.setenv("E2E_COURSE_PRESET", "huge")
    with pytest.raises(PresetError, match="huge"):
        get_preset()
