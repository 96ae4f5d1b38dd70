"""DAgger's rollouts: the model drives (beta mixture), the expert labels every frame."""
import numpy as np
import pytest

from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.controls import Controls
from e2e_course.drive.drivers.base import Driver, DriverOutput
from e2e_course.drive.drivers.dagger import DaggerDriver, beta_schedule
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.loop import Observer, run_episode


class SteerRight(Driver):
    """A 'model' that always steers 20 right: easy to tell from the expert."""

    def act(self, obs):
        return DriverOutput(Controls(20.0, 20.0), strategy="model")


class Log(Observer):
    def __init__(self):
        self.rows = []

    def step(self, obs, decision, next_obs):
        self.rows.append((decision.controls.steering, decision.target.steering, decision.strategy,
                          obs.status.lateral_offset))


def test_the_model_drives_and_the_expert_labels_every_frame():
    backend = HighwayBackend(scenario={"vehicles_count": 0, "curves": False, "initial_lane_id": 1}, frames=False)
    expert = ExpertDriver(mix="100,0,0")
    log = Log()
    run_episode(backend, DaggerDriver(SteerRight(), expert, beta=0.0), [log], seed=0, duration=2)
    executed, labels, strategies, lateral = map(np.array, zip(*log.rows))
    assert set(strategies) == {"dagger"} and np.all(executed == 20.0)   # beta 0: only the model drives
    assert lateral[-1] > 0.5                                           # ... and it drifts right
    assert labels[-1] < -10                                            # the expert's label steers back left
    assert labels[-1] == pytest.approx(np.clip(expert.lateral_law(backend.status()), -100, 100), abs=25)


def test_beta_mixes_expert_and_model_steps():
    backend = HighwayBackend(scenario={"vehicles_count": 0, "curves": False}, frames=False)
    d = DaggerDriver(SteerRight(), ExpertDriver(mix="100,0,0"), beta=0.5, seed=1)
    run_episode(backend, d, seed=3, duration=6)
    assert 0.35 < d.expert_steps / d.steps < 0.65
    assert [beta_schedule(i) for i in range(4)] == [1.0, 0.5, 0.25, 0.125]
    with pytest.raises(ValueError, match="probability"):
        DaggerDriver(SteerRight(), ExpertDriver(), beta=1.5)
