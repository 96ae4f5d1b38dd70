import numpy as np
import pytest

from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.drive.drivers.expert import ExpertDriver, MixError, parse_mix
from e2e_course.drive.loop import Observer, run_episode


class Log(Observer):
    def __init__(self):
        self.rows = []

    def step(self, obs, d, nxt):
        t = d.target
        self.rows.append((d.strategy, d.controls.steering, t.steering, d.controls.throttle,
                          nxt.status.lateral_offset, nxt.status.collided, nxt.status.out_of_lane))


def test_expert_drives_ten_minutes_in_traffic_without_collision_or_departure():
    b = HighwayBackend(scenario={"start_station": 150.0, "duration": 700, "vehicles_count": 20}, frames=False)
    e = ExpertDriver(seed=0)
    log = Log()
    s = run_episode(b, e, [log], seed=0, duration=600, on_failure="ignore")
    assert s.time == pytest.approx(600, abs=0.1) and s.ended_by == "duration"
    assert s.collisions == 0 and s.lane_departures == 0
    assert s.distance > 9_000
    strategies = np.array([r[0] for r in log.rows])
    share = {k: (strategies == k).mean() * 100 for k in ("lane_center", "recovery", "braking")}
    for k, target in {"lane_center": 45, "recovery": 20, "braking": 35}.items():
        assert abs(share[k] - target) < 5, share
    throttle = np.array([r[3] for r in log.rows])
    assert (throttle[strategies == "braking"] < -10).mean() > 0.1       # it really brakes
    steer = np.array([r[1] for r in log.rows])
    assert np.abs(np.diff(steer)).max() < 6.0       # rate-limited stick (45 units/s) plus small noise


def test_drift_labels_are_corrective_unless_executed_is_asked():
    for mode in ("corrective", "executed"):
        b = HighwayBackend(scenario={"vehicles_count": 4, "curves": False}, frames=False)
        e = ExpertDriver(mix="0,100,0", label_mode=mode, seed=1)
        log = Log()
        run_episode(b, e, [log], seed=1, duration=30)
        rows = [r for r in log.rows if r[0] == "recovery"]
        lat = np.array([r[4] for r in rows])
        assert np.abs(lat).max() > 0.8                       # it let the car drift to the marking
        executed, label = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
        if mode == "executed":
            assert np.array_equal(executed, label)
        else:
            drifting = np.abs(executed - label) > 1.0
            assert drifting.mean() > 0.2
            # during the drift the label steers back towards the centre: opposite sign to the offset
            moving_out = drifting & (np.abs(lat) > 0.3)
            assert (np.sign(label[moving_out]) == -np.sign(lat[moving_out])).mean() > 0.9


@pytest.mark.parametrize("mix,msg", [("50,50", "three"), ("40,40,40", "sum"), ("-5,70,35", ">= 0"),
                                     ("a,b,c", "numbers")])
def test_bad_mix(mix, msg):
    with pytest.raises(MixError, match=msg):
        parse_mix(mix)


def test_mix_parsing():
    assert parse_mix("45,20,35") == {"lane_center": 45, "recovery": 20, "braking": 35}
    assert parse_mix(None)["braking"] == 35
