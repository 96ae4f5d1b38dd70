"""DAgger's rollouts: the model drives (beta mixture), the expert labels every frame."""
from dataclasses import replace

import numpy as np
import pytest

from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.controls import Controls
from e2e_course.data.dataset import open_dataset
from e2e_course.drive.drivers.base import Driver, DriverOutput
from e2e_course.drive.drivers.dagger import DaggerDriver, beta_schedule
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.loop import Observer, run_episode
from e2e_course.experiments.dagger import DaggerPlan, record_dagger
from e2e_course.learn.train import TrainConfig
from e2e_course.learn.train_one import train_one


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


# -- a DAgger round's rollouts: several seeds, side by side, one dataset -----------------------------------
@pytest.fixture(scope="module")
def pilotnet(tmp_path_factory):
    """A quick PilotNet: one epoch on 120 frames of the sample dataset."""
    config = TrainConfig.from_preset("quick", model="pilotnet", epochs=1, train_frames=120, val_frames=30, seed=0)
    return train_one("datasets/sample", tmp_path_factory.mktemp("run") / "pilotnet", config, progress=False,
                     log=lambda *a: None)["checkpoint"]


def in_order(ds):
    """(meta, labels, frames) sorted by episode and step (lanes commit their chunks in any order)."""
    order = np.lexsort((ds.meta["step"], ds.meta["episode"]))
    return ds.meta[order], ds.controls[order], ds.frames_at(order)


def test_a_dagger_round_records_several_seeds_side_by_side_as_it_would_one_at_a_time(pilotnet, tmp_path):
    plan = DaggerPlan(pilotnet, {"cruise": 2, "curves": 2}, seconds=2.0, beta=0.5, first_seed=5000, vehicles_count=6,
                      batch=3)
    record_dagger(tmp_path / "lockstep", plan)
    record_dagger(tmp_path / "alone", replace(plan, batch=1))
    side, alone = open_dataset(tmp_path / "lockstep"), open_dataset(tmp_path / "alone")
    assert side.manifest["seeds"] == [5000, 5001, 5002, 5003] and len(side) == 4 * 30
    assert [(e["episode"], e["seed"], e["level"], e["frames"]) for e in side.manifest["episodes"]] == \
        [(0, 5000, "cruise", 30), (1, 5001, "cruise", 30), (2, 5002, "curves", 30), (3, 5003, "curves", 30)]
    assert set(side.strategies) == {"dagger"} and side.manifest["settings"]["beta_schedule"] == "beta = 0.5^round"
    assert side.manifest["settings"]["scenarios"]["curves"]["s_bends"] is True        # in the failing level's world
    (meta_s, labels_s, frames_s), (meta_a, labels_a, frames_a) = in_order(side), in_order(alone)
    for key in ("episode", "seed", "step", "strategy", "lane_index"):
        assert np.array_equal(meta_s[key], meta_a[key])
    # One batched forward sums in another order than a forward of one frame: the model's outputs differ in the
    # last float bits, the simulator carries that into the state, and the labels follow it to within 1e-3
    # stick units; a rendered pixel differs by at most one intensity level, in a handful of pixels.
    assert np.abs(labels_s - labels_a).max() < 1e-3
    assert np.abs(meta_s["executed_steering"] - meta_a["executed_steering"]).max() < 1e-2
    diff = np.abs(frames_s.astype(int) - frames_a)
    assert diff.max() <= 1 and (diff > 0).mean() < 1e-3
    record_dagger(tmp_path / "lockstep", plan)                      # done: nothing driven or written again
    assert len(open_dataset(tmp_path / "lockstep")) == 120


def test_a_stopped_dagger_round_resumes_with_the_seeds_it_has_not_recorded(pilotnet, tmp_path):
    plan = DaggerPlan(pilotnet, {"cruise": 3}, seconds=1.0, beta=0.0, first_seed=6000, vehicles_count=4, batch=2)
    record_dagger(tmp_path / "d", replace(plan, levels={"cruise": 1}))        # as if stopped after one seed
    record_dagger(tmp_path / "d", plan)
    ds = open_dataset(tmp_path / "d")
    assert ds.manifest["seeds"] == [6000, 6001, 6002] and len(ds) == 45
    assert sorted(e["episode"] for e in ds.manifest["episodes"]) == [0, 1, 2]          # each lane its own episode
