import pytest
from fakes import DriftBackend

from e2e_course.drive.drivers import ConstantDriver
from e2e_course.drive.loop import Observer, run_episode


class Count(Observer):
    def __init__(self):
        self.starts = self.steps = self.ends = 0

    def episode_start(self, summary, obs):
        self.starts += 1

    def step(self, obs, decision, next_obs):
        assert next_obs.status.time > obs.status.time
        self.steps += 1

    def episode_end(self, summary):
        self.ends += 1


def test_duration_bounds_the_episode_and_observers_see_every_step():
    obs = Count()
    s = run_episode(DriftBackend(), ConstantDriver(0, 10), [obs], seed=1, duration=2.0)
    assert s.steps == 20 and obs.steps == 20 and obs.starts == obs.ends == 1
    assert s.time == pytest.approx(2.0) and s.distance == pytest.approx(40.0)
    assert s.failures == 0 and s.ended_by == "duration" and len(s.driver_ms) == 20


def test_stop_on_first_failure_records_its_time():
    s = run_episode(DriftBackend(), ConstantDriver(40, 10), duration=10, on_failure="stop")
    # 0.4 m per step: |lat| > 3 m on step 8
    assert s.steps == 8 and s.lane_departures == 1 and s.failure_times == [pytest.approx(0.8)]
    assert s.ended_by == "failure"


def test_reset_policy_intervenes_and_goes_on():
    b = DriftBackend()
    s = run_episode(b, ConstantDriver(40, 10), duration=4.0, on_failure="reset")
    assert s.steps == 40 and b.interventions == 5 and s.lane_departures == 5
    assert s.failure_times == [pytest.approx(x) for x in (0.8, 1.6, 2.4, 3.2, 4.0)]


def test_collision_is_counted_once_not_as_departure():
    s = run_episode(DriftBackend(crash_at_step=3), ConstantDriver(0, 10), duration=1.0, on_failure="ignore")
    assert s.collisions == 1 and s.lane_departures == 0 and s.steps == 10


def test_unknown_failure_policy():
    with pytest.raises(ValueError, match="on_failure"):
        run_episode(DriftBackend(), ConstantDriver(), on_failure="pray")
