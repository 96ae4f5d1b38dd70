"""The course's one failure rule (drive/loop.py's EpisodeSummary), known answers: 3 takeovers
in 60 s give 70 % autonomy per episode, in the aggregate, in the statistics and in a results file."""
import json

import pytest
from test_evaluate import trace

from e2e_course.drive.loop import FAILURE_COUNTS, EpisodeSummary, autonomy_percent, run_episode
from e2e_course.evaluation.metrics import aggregate, episode_metrics, finite_json
from e2e_course.evaluation.stats import Bootstrap, compare_runs, intervals_of, summarise

FAST = Bootstrap(resamples=2000)


def three_takeovers(seed=10_000):
    return EpisodeSummary(0, seed, steps=600, time=60.0, interventions=3, failure_times=[10.0, 20.0, 30.0],
                          failure_kinds=["intervention"] * 3, wall_seconds=6.0, driver_ms=[1.0])


def test_three_takeovers_in_60_s_are_70_percent_in_the_summary_and_the_episode():
    s = three_takeovers()
    assert s.failures == 3 and s.autonomy_percent == pytest.approx(70.0)
    m = episode_metrics(s, trace([0.1], [25]))
    assert (m.interventions, m.failures, m.failed, m.time_to_failure_s) == (3, 3, True, 10.0)
    assert m.autonomy_percent == pytest.approx(70.0)


def test_three_takeovers_are_70_percent_in_the_aggregate_and_the_statistics(tmp_path):
    a = aggregate([episode_metrics(three_takeovers(10_000 + k), trace([0.1], [25])) for k in range(4)])
    assert a["autonomy_percent"] == pytest.approx(70.0) and a["failures"] == 12 and a["interventions"] == 12
    assert summarise(a, FAST)["autonomy_percent"].estimate == pytest.approx(70.0)
    assert a["intervals"]["autonomy_percent"]["estimate"] == pytest.approx(70.0)
    path = tmp_path / "m.json"
    path.write_text(json.dumps(finite_json(a)))
    stated = json.loads(path.read_text())
    assert intervals_of(stated)["autonomy_percent"].estimate == pytest.approx(70.0)
    assert compare_runs(stated, stated, bootstrap=FAST).autonomy["A"].estimate == pytest.approx(70.0)


def test_every_kind_of_failure_counts_once():
    s = EpisodeSummary(0, 1, time=120.0, collisions=1, lane_departures=2, driver_failures=1, interventions=1)
    assert s.failures == 5 == sum(getattr(s, k) for k in FAILURE_COUNTS)
    assert s.autonomy_percent == pytest.approx(75.0)
    assert autonomy_percent(100, 60.0) == 0.0 and autonomy_percent(0, 0.0) == 0.0


def test_a_takeover_in_the_loop_is_a_failure_without_a_reset():
    from fakes import DriftBackend

    from e2e_course.drive.drivers import ConstantDriver

    class TakeoverBackend(DriftBackend):
        """A person takes over at 2 s: an intervention, neither a collision nor a departure."""

        def step(self, controls):
            obs = super().step(controls)
            obs.status.collided = obs.status.out_of_lane = False
            obs.status.intervention = abs(obs.status.time - 2.0) < 1e-6
            return obs

        def intervene(self):
            raise AssertionError("a person already took over: the loop must not reset the car")

    s = run_episode(TakeoverBackend(), ConstantDriver(0.0, 20.0), duration=12.0, on_failure="reset")
    assert s.interventions == 1 and s.failures == 1 and s.failure_kinds == ["intervention"]
    assert s.time == pytest.approx(12.0) and s.autonomy_percent == pytest.approx(50.0)
