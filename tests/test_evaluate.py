import json

import numpy as np
import pytest
import torch
from fakes import DriftBackend

from e2e_course.learn.checkpoint import make_meta, save_checkpoint
from e2e_course.cli import main
from e2e_course.controls import FULL_BRAKE, Controls
from e2e_course.drive.drivers.model import ModelDriver, ModelMismatchError
from e2e_course.evaluation.metrics import (
    METRIC_KEYS,
    EvalConfig,
    aggregate,
    episode_metrics,
    load_scenario_config,
    propose_mix,
)
from e2e_course.drive.loop import EpisodeSummary, autonomy_percent, run_episode
from e2e_course.learn.models import PilotNet
from e2e_course.data.preprocess import PreprocessConfig, default_config
from e2e_course.sim.scenarios import EVAL_SEED_BASE, SUITES, ScenarioError, level_names


def make_checkpoint(path, config=None, **extra):
    torch.manual_seed(0)
    model = PilotNet()
    config = config or default_config((66, 232, 3), "highway")
    save_checkpoint(path, model, make_meta(model, config.to_dict(), "abc", 1, 0.1, **extra))
    return path


def trace(lat, speed):
    return {"lateral_offset": np.asarray(lat, float), "speed": np.asarray(speed, float)}


def test_metrics_of_a_constructed_episode():
    s = EpisodeSummary(episode=0, seed=7, steps=600, time=60.0, distance=1200.0, collisions=1,
                       lane_departures=1, failure_times=[10.0, 40.0], wall_seconds=10.0, driver_ms=[1, 2, 3, 4])
    m = episode_metrics(s, trace([0.5, -0.5, 1.0, np.nan], [20, 22, 24, 26]))
    assert m.time_to_failure_s == 10.0 and m.failed
    assert m.autonomy_percent == pytest.approx(80.0)          # (1 - 2 * 6 / 60) * 100
    assert m.mean_abs_lateral_offset_m == pytest.approx(2 / 3) and m.mean_speed_mps == 23.0
    assert m.fps == 60.0 and m.latency_ms_p50 == 2.5


def test_aggregate_over_episodes():
    clean = EpisodeSummary(0, 1, steps=900, time=90.0, wall_seconds=30.0, driver_ms=[1.0])
    bad = EpisodeSummary(1, 2, steps=900, time=90.0, collisions=3, failure_times=[5.0, 50.0, 70.0],
                         wall_seconds=30.0, driver_ms=[3.0])
    a = aggregate([episode_metrics(clean, trace([0.1], [25])), episode_metrics(bad, trace([0.3], [25]))])
    assert set(METRIC_KEYS) <= set(a)
    assert a["mean_time_to_failure_s"] == pytest.approx(47.5) and a["median_time_to_failure_s"] == pytest.approx(47.5)
    assert a["autonomy_percent"] == pytest.approx(90.0)       # 3 failures x 6 s over 180 s
    assert a["collisions"] == 3 and a["episodes_without_failure"] == 1
    assert a["mean_abs_lateral_offset_m"] == pytest.approx(0.2) and a["model_latency_ms_p50"] == 2.0
    assert autonomy_percent(100, 60) == 0.0


def test_model_driver_gain_cap_and_nan(tmp_path):
    d = ModelDriver(make_checkpoint(tmp_path / "m.pt"))
    out = d.controls_from_prediction(0.2, 0.9)
    assert out.controls == Controls(30.0, 36.0)               # 0.2 x 100 x 1.5; 60 % of 60
    assert d.controls_from_prediction(0.9, -0.5).controls == Controls(100.0, -30.0)
    nan = d.controls_from_prediction(float("nan"), 0.1)
    assert nan.controls == FULL_BRAKE and nan.stop and nan.failure
    d2 = ModelDriver(tmp_path / "m.pt", steering_gain=1.0, throttle_cap=1.0)
    assert d2.controls_from_prediction(0.2, 0.9).controls == Controls(20.0, 54.0)


def test_model_driver_predicts_from_the_checkpoint_preprocessing(tmp_path):
    d = ModelDriver(make_checkpoint(tmp_path / "m.pt"))
    frame = np.random.default_rng(0).integers(0, 255, (66, 232, 3), dtype=np.uint8)
    from e2e_course.data.preprocess import preprocess
    with torch.no_grad():
        expected = d.model(preprocess(frame, d.config)[None])[0].numpy()
    threads = torch.get_num_threads()
    assert np.allclose(d.predict(frame), expected, atol=1e-6)
    assert torch.get_num_threads() == threads          # one thread for the prediction, then restored


def test_nan_model_brakes_and_ends_as_a_failure(tmp_path):
    d = ModelDriver(make_checkpoint(tmp_path / "m.pt", config=PreprocessConfig()))
    d.predict = lambda frame: (float("nan"), 0.0)
    backend = DriftBackend()
    sent = []
    step = backend.step
    backend.step = lambda c: (sent.append(c), step(c))[1]
    s = run_episode(backend, d, duration=5.0, on_failure="reset")
    assert s.ended_by == "driver_failure" and s.driver_failures == 1 and s.failures == 1
    assert sent == [FULL_BRAKE]


def test_mismatched_checkpoint_is_refused_before_driving(tmp_path):
    from e2e_course.drive.backends.highway import HighwayBackend
    wide = PreprocessConfig(left=0, right=400)
    d = ModelDriver(make_checkpoint(tmp_path / "m.pt", config=wide))
    with pytest.raises(ModelMismatchError, match="right"):
        d.check_backend(HighwayBackend(frames=False, scenario={"vehicles_count": 0}))
    d = ModelDriver(make_checkpoint(tmp_path / "g.pt", frame_shape=[480, 640, 3], backend="gta"))
    with pytest.raises(ModelMismatchError, match="480, 640"):
        d.check_backend(HighwayBackend(frames=False, scenario={"vehicles_count": 0}))


def test_scenario_config_validation(tmp_path):
    assert load_scenario_config('{"lanes_count": 3, "curves": false}') == {"lanes_count": 3, "curves": False}
    f = tmp_path / "s.json"
    f.write_text('{"vehicles_count": 30}')
    assert load_scenario_config(str(f)) == {"vehicles_count": 30}
    for bad, msg in [('{"lanes": 3}', "unknown setting 'lanes'"), ('{"curves": 1}', "true or false"),
                     ('{"lanes_count": 2.5}', "whole number"), ("[1, 2]", "JSON object"),
                     ('{"lanes_count": ', "not valid JSON"), ("nope.json", "no such file"),
                     ('{"vehicles_count": "many"}', "number")]:
        with pytest.raises(ScenarioError, match=msg):
            load_scenario_config(bad)


def test_propose_mix_follows_the_dominant_failure():
    mix = {"lane_center": 45.0, "recovery": 20.0, "braking": 35.0}
    new, why = propose_mix({"lane_departures": 5, "collisions": 1}, mix)
    assert new == {"lane_center": 35.0, "recovery": 30.0, "braking": 35.0} and "departures" in why
    new, why = propose_mix({"lane_departures": 0, "collisions": 2}, mix)
    assert new["braking"] == 45.0 and sum(new.values()) == 100
    assert propose_mix({"lane_departures": 0, "collisions": 0}, mix)[0] == mix


def test_evaluate_command_writes_the_json_schema(tmp_path, capsys):
    out = tmp_path / "m.json"
    rc = main(["evaluate", "--driver", "constant", "--episodes", "2", "--duration", "4",
               "--scenario-config", '{"vehicles_count": 3}', "--json", str(out), "--no-progress"])
    assert rc == 0
    m = json.loads(out.read_text())["drivers"]["constant"]
    assert set(METRIC_KEYS) <= set(m) and m["episodes"] == 2 and len(m["per_episode"]) == 2
    assert m["per_episode"][0]["seed"] == 10_000
    assert m["bootstrap"] == {"method": "BCa", "confidence": 0.95, "resamples": 9999, "seed": 0, "over": "episodes"}
    for key in ("mean_time_to_failure_s", "median_time_to_failure_s", "autonomy_percent"):
        iv = m["intervals"][key]
        assert iv["low"] <= iv["estimate"] <= iv["high"] and iv["n"] == 2 and iv["confidence"] == 0.95
    assert m["intervals"]["mean_time_to_failure_s"]["estimate"] == pytest.approx(m["mean_time_to_failure_s"])
    assert m["intervals"]["autonomy_percent"]["estimate"] == pytest.approx(m["autonomy_percent"])
    assert main(["evaluate", "--driver", "expert", "--json", str(out), "--scenario-config", '{"lanez": 1}']) == 2
    assert "unknown setting" in capsys.readouterr().err


def test_the_eval_config_comes_from_the_preset_with_overrides():
    c = EvalConfig.from_preset("quick", episodes=3, seconds=None, workers=2)
    assert (c.preset, c.episodes, c.seconds, c.vehicles_count, c.workers) == ("quick", 3, 30, 12, 2)
    assert level_names(c.levels) == ["cruise", "curves"]                 # the quick preset's own suite
    assert level_names(EvalConfig.from_preset("laptop").levels) == list(SUITES["standard"])   # not the hard levels
    assert EvalConfig.from_preset("quick", levels="lag").levels == "lag"
    assert c.seeds == [EVAL_SEED_BASE, EVAL_SEED_BASE + 1, EVAL_SEED_BASE + 2]
    with pytest.raises(AttributeError):
        c.episodes = 4
