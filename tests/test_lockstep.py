"""Episodes in lockstep (drive/lockstep.py): the same results as one at a time, a batch size chosen
from the driver's cost, results written per episode so a job resumes, a dead worker reported."""
import json
import multiprocessing
import os
import signal
import threading
import time
from dataclasses import asdict, replace

import numpy as np
import pytest

from e2e_course.cli import main
from e2e_course.controls import Controls
from e2e_course.drive.backends import make_backend
from e2e_course.drive.drivers.base import Driver, DriverOutput
from e2e_course.drive.drivers.model import ModelDriver
from e2e_course.drive.lockstep import BatchError, auto_batch, check_count
from e2e_course.drive.loop import run_episode
from e2e_course.evaluation.benchmark import CONSTANT, EXPERT, WorkerDiedError, model_spec, run_job, run_suite
from e2e_course.evaluation.metrics import EvalConfig, TraceObserver, episode_metrics
from e2e_course.sim.scenarios import LEVELS
from e2e_course.sim.scenarios import level_scenario as scenario_of
from e2e_course.learn.train import TrainConfig
from e2e_course.learn.train_one import train_one

SHORT = EvalConfig.from_preset("quick", episodes=4, seconds=8, vehicles_count=12, progress=False)
EXACT = ("seed", "duration_s", "time_to_failure_s", "failed", "collisions", "lane_departures", "driver_failures",
         "autonomy_percent", "failure_kinds")
CLOSE = ("distance_m", "mean_abs_lateral_offset_m", "mean_speed_mps")


@pytest.fixture(scope="module")
def pilotnet(tmp_path_factory):
    """A quick PilotNet: one epoch on 300 frames of the sample dataset."""
    config = TrainConfig.from_preset("quick", model="pilotnet", epochs=1, train_frames=300, val_frames=60, seed=0)
    return train_one("datasets/sample", tmp_path_factory.mktemp("run") / "pilotnet", config, progress=False,
                     log=lambda *a: None)["checkpoint"]


def level_seeds(level, episodes):
    return LEVELS[level].seeds(episodes)


def level_scenario(level, config):
    return scenario_of(level, config.vehicles_count, config.seconds)


def job(spec, level="cruise", config=SHORT, **extra):
    return {"driver": spec["kind"], "spec": spec, "level": level, "scenario": level_scenario(level, config),
            "view": "dashcam", "seeds": level_seeds(level, config.episodes), "config": config,
            "threads": 1, **extra}


def same_episodes(a, b):
    for x, y in zip(a["per_episode"], b["per_episode"], strict=True):
        assert {k: x[k] for k in EXACT} == {k: y[k] for k in EXACT}
        assert [x[k] for k in CLOSE] == pytest.approx([y[k] for k in CLOSE], rel=1e-5)


def test_a_model_batched_three_wide_drives_the_episodes_it_drives_one_at_a_time(pilotnet):
    one, three = run_job(job(model_spec(pilotnet, batch=1))), run_job(job(model_spec(pilotnet, batch=3)))
    assert one["batch"] == 1 and three["batch"] == 3
    same_episodes(one, three)
    assert one["first_trace"]["time"] == three["first_trace"]["time"]
    for key in ("lateral_offset", "speed", "steering", "throttle"):
        assert np.allclose(one["first_trace"][key], three["first_trace"][key], atol=1e-3)
    # batch 1 is run_episode itself: the same floats, bit for bit
    backend = make_backend("highway", scenario=level_scenario("cruise", SHORT), view="dashcam")
    trace = TraceObserver()
    s = run_episode(backend, ModelDriver(pilotnet, cpu_threads=1), [trace], seed=level_seeds("cruise", 1)[0],
                    duration=SHORT.seconds, on_failure="reset")
    alone = asdict(episode_metrics(s, trace.arrays()))
    assert {k: alone[k] for k in EXACT + CLOSE} == {k: one["per_episode"][0][k] for k in EXACT + CLOSE}


def test_drivers_with_per_step_state_get_a_copy_per_lane():
    one = run_job(job(EXPERT, frames=False, batch=1))
    three = run_job(job(EXPERT, frames=False, batch=3))
    assert one["per_episode"] == [{**e, "fps": a["fps"], "latency_ms_p50": a["latency_ms_p50"],
                                   "latency_ms_p95": a["latency_ms_p95"]}
                                  for e, a in zip(three["per_episode"], one["per_episode"])]


class Costly(Driver):
    """Decides in ``per_call`` + ``per_frame`` x K seconds."""

    shares_episodes = True

    def __init__(self, per_call, per_frame):
        self.per_call, self.per_frame = per_call, per_frame

    def act(self, obs):
        return self.act_batch([obs])[0]

    def act_batch(self, observations):
        time.sleep(self.per_call + self.per_frame * len(observations))
        return [DriverOutput(Controls(0.0, 20.0))] * len(observations)


def test_the_batch_grows_while_it_cuts_the_cost_per_frame():
    assert auto_batch(Costly(0.02, 0.0), (88, 200, 3), episodes=10) == 8          # the cap
    assert auto_batch(Costly(0.02, 0.0), (88, 200, 3), episodes=3) == 3           # the job's episodes
    assert auto_batch(Costly(0.0, 0.01), (88, 200, 3), episodes=10) == 1          # no gain from batching
    assert auto_batch(Costly(0.02, 0.0), (88, 200, 3), episodes=10, limit=1) == 1
    assert auto_batch(Driver(), (88, 200, 3), episodes=10) == 1                   # no batched decisions


def test_a_batch_or_worker_count_below_one_is_refused(tmp_path, capsys):
    assert check_count(None, "--batch") is None and check_count(3, "--batch") == 3
    for bad in (0, -2, 1.5):
        with pytest.raises(BatchError, match="--batch must be a whole number >= 1"):
            check_count(bad, "--batch")
    for option in ("--batch", "--workers"):
        with pytest.raises(SystemExit) as exit_:          # the option's range type stops it while parsing
            main(["evaluate", "--driver", "constant", "--preset", "quick", option, "0", "--json",
                  str(tmp_path / "m.json")])
        assert exit_.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"argument {option}: must be a whole number in [1, 64], got '0'" in err[0]
    assert not (tmp_path / "m.json").exists()
    with pytest.raises(BatchError, match="workers"):
        run_suite({"constant": CONSTANT}, replace(SHORT, levels="cruise", workers=0), tmp_path)


def test_a_job_resumes_from_the_episodes_it_wrote(tmp_path):
    settings = {"anything": "the job's settings"}
    spec = job(CONSTANT, frames=False, episodes=str(tmp_path / "constant.episodes"), settings=settings)
    first = run_job(spec)
    files = sorted((tmp_path / "constant.episodes").glob("*.json"))
    assert [int(f.stem) for f in files] == spec["seeds"]
    kept, redone = files[1], files[2]
    record = json.loads(kept.read_text())
    record["metrics"]["distance_m"] = 12345.0
    kept.write_text(json.dumps(record))
    redone.unlink()
    again = run_job(spec)
    by_seed = {e["seed"]: e for e in again["per_episode"]}
    assert by_seed[int(kept.stem)]["distance_m"] == 12345.0                        # read, not driven again
    assert by_seed[int(redone.stem)]["distance_m"] == first["per_episode"][2]["distance_m"]   # driven again
    other = run_job({**spec, "settings": {"anything": "else"}})                    # other settings: all redone
    assert {e["seed"]: e["distance_m"] for e in other["per_episode"]} == \
        {e["seed"]: e["distance_m"] for e in first["per_episode"]}


def test_a_worker_that_dies_is_named_with_its_seed_and_the_suite_resumes(tmp_path):
    long = replace(SHORT, episodes=8, seconds=6, vehicles_count=4, levels="cruise,unseen", workers=2)
    outcome = {}

    def suite():
        try:
            outcome["result"] = run_suite({"constant": CONSTANT}, long, tmp_path, log=None)
        except Exception as exc:          # noqa: BLE001 - the test looks at it below
            outcome["error"] = exc
    thread = threading.Thread(target=suite)
    thread.start()
    folder = tmp_path / "eval" / "cruise" / "constant.episodes"
    deadline = time.time() + 240
    while not list(folder.glob("*.json")) and time.time() < deadline:
        time.sleep(0.02)
    for child in multiprocessing.active_children():
        os.kill(child.pid, signal.SIGKILL)
    thread.join(240)
    error = outcome.get("error")
    assert isinstance(error, WorkerDiedError), outcome
    assert "(constant, cruise) at seed" in str(error) and "episodes written" in str(error)
    written = {f.name: f.read_bytes() for f in folder.glob("*.json")}
    assert written
    again = run_suite({"constant": CONSTANT}, long, tmp_path, log=None)
    rows = again["levels"]["cruise"]["drivers"]["constant"]["per_episode"]
    assert [r["seed"] for r in rows] == level_seeds("cruise", 8)
    assert not folder.exists() and (tmp_path / "eval" / "cruise" / "constant.json").is_file()
