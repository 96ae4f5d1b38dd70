"""Notebooks 03 and 04's exercise checks: right answers pass, wrong or missing ones get a hint, none raises."""
import json

import numpy as np
import pytest
from fakes import LearnableBackend, record_labelled

from e2e_course.exercises import drive as dx
from e2e_course.exercises import train as tx


def verdict(capsys, ok, fn, *args, **kwargs):
    assert fn(*args, **kwargs) is ok
    return capsys.readouterr().out


# -- notebook 03 ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return record_labelled(tmp_path_factory.mktemp("ds") / "lines", LearnableBackend, 4, 25)


def test_throttle_baseline(capsys, data):
    from e2e_course.data.dataset import open_dataset
    from e2e_course.experiments.pipeline import baseline_val_loss
    from e2e_course.learn.train import TrainConfig, prepare_indices
    ds = open_dataset(data)
    # the learner's way: the split of section 4, normalised labels, the throttle column
    train_idx, val_idx, _ = prepare_indices(ds, TrainConfig.from_preset("quick", seed=0))
    y = ds.controls / np.array([100, 60], np.float32)
    want = float(((y[val_idx, 1] - y[train_idx, 1].mean()) ** 2).mean())
    assert "right: " in verdict(capsys, True, tx.check_throttle_baseline, want, data, "quick")
    both = baseline_val_loss(ds, "quick", 0)                      # what section 4 prints
    steering = float(((y[val_idx, 0] - y[train_idx, 0].mean()) ** 2).mean())
    raw = ds.controls
    unnormalised = float(((raw[val_idx, 1] - raw[train_idx, 1].mean()) ** 2).mean())
    misses = [verdict(capsys, False, tx.check_throttle_baseline, both, data, "quick"),
              verdict(capsys, False, tx.check_throttle_baseline, steering, data, "quick"),
              verdict(capsys, False, tx.check_throttle_baseline, unnormalised, data, "quick"),
              verdict(capsys, False, tx.check_throttle_baseline, want + 1.0, data, "quick")]
    assert "throttle column alone" in misses[0] and "steering column" in misses[1]
    assert "paper units" in misses[2] and "is not it" in misses[3]
    assert all(f"{want:.4f}" not in m and f"{want:g}" not in m for m in misses)
    assert "give one number" in verdict(capsys, False, tx.check_throttle_baseline, "x", data, "quick")
    assert "cannot read the dataset" in verdict(capsys, False, tx.check_throttle_baseline, 0.1, data.parent / "none")


def test_head_parameters(capsys):
    assert tx.head_parameters(6720, (128,)) == 6720 * 128 + 128 + 128 * 2 + 2
    assert "right: 860,546" in verdict(capsys, True, tx.check_head_parameters, 860_546)
    assert "first layer's weights only" in verdict(capsys, False, tx.check_head_parameters, 6720 * 128)
    assert "bias" in verdict(capsys, False, tx.check_head_parameters, 860_546 - 130)
    assert "only the head" in verdict(capsys, False, tx.check_head_parameters, 860_546 + 2_958_848)
    assert "6,720 numbers" in verdict(capsys, False, tx.check_head_parameters, 12)
    assert "whole number" in verdict(capsys, False, tx.check_head_parameters, None)
    # the default head (256, 64) of the VGG-19 transfer model, as build_model counts it
    from e2e_course.learn.models import build_model, count_parameters
    assert verdict(capsys, True, tx.check_head_parameters, count_parameters(build_model("vgg19"))[0], "vgg19", (256, 64))


def done_file(run_dir, feature_seconds=10.0):
    history = [{"epoch": 1, "val_loss": 0.20, "train_seconds": 2.0, "val_seconds": 0.5},
               {"epoch": 2, "val_loss": 0.09, "train_seconds": 2.0, "val_seconds": 0.5},
               {"epoch": 3, "val_loss": 0.08, "train_seconds": 2.0, "val_seconds": 0.5}]
    run_dir.mkdir(parents=True)
    (run_dir / "pipeline_done.json").write_text(json.dumps({"history": history, "feature_seconds": feature_seconds}))
    return run_dir


def test_time_to_reach(capsys, tmp_path):
    run = done_file(tmp_path / "efficientnet_lite0")
    assert "right: 15.0 s, of which 10.0 s" in verdict(capsys, True, tx.check_time_to_reach, 15.0, run, 0.1)
    assert "feature pass" in verdict(capsys, False, tx.check_time_to_reach, 5.0, run, 0.1)
    assert "val_seconds" in verdict(capsys, False, tx.check_time_to_reach, 14.0, run, 0.1)
    assert "up to and including" in verdict(capsys, False, tx.check_time_to_reach, 17.5, run, 0.1)
    assert "never reached" in verdict(capsys, False, tx.check_time_to_reach, 1.0, run, 0.01)
    assert "one number of seconds" in verdict(capsys, False, tx.check_time_to_reach, None, run, 0.1)
    assert "no finished run" in verdict(capsys, False, tx.check_time_to_reach, 15.0, tmp_path / "missing", 0.1)


FAST = {"preset": "quick", "progress": False, "log": None}


@pytest.fixture(scope="module")
def default_run(data, tmp_path_factory):
    from e2e_course.learn.train import train
    root = tmp_path_factory.mktemp("runs")
    train(data, "pilotnet", root / "pilotnet", **FAST)
    return root


def test_dropout_run(capsys, data, default_run):
    from e2e_course.learn.train import train
    root = default_run
    assert "no run in" in verdict(capsys, False, tx.check_dropout_run, 0.0, root / "exercise-dropout", preset="quick")
    train(data, "pilotnet", root / "short", model_config={"dropout": 0.3}, epochs=1, **FAST)
    assert "epochs differ" in verdict(capsys, False, tx.check_dropout_run, 0.0, root / "short", preset="quick")
    train(data, "pilotnet", root / "wrong", model_config={"dropout": 0.1}, **FAST)
    assert "dropout is 0.1" in verdict(capsys, False, tx.check_dropout_run, 0.0, root / "wrong", preset="quick")
    run = root / "exercise-dropout"
    train(data, "pilotnet", run, model_config={"dropout": 0.3}, **FAST)
    # the learner's reading of history.json: the best epoch's train_loss - val_loss
    rows = json.loads((run / "history.json").read_text())["epochs"]
    best = min(rows, key=lambda e: e["val_loss"])
    gap = best["train_loss"] - best["val_loss"]
    out = verdict(capsys, True, tx.check_dropout_run, gap, run, preset="quick")
    assert "right: train - val" in out and "without dropout" in out
    misses = [verdict(capsys, False, tx.check_dropout_run, gap + 0.5, run, preset="quick"),
              verdict(capsys, False, tx.check_dropout_run, -gap if abs(gap) > 1e-3 else gap + 1, run, preset="quick")]
    assert all(f"{gap:+.4f}" not in m and f"{gap:.4f}" not in m for m in misses)
    assert "now give one number" in verdict(capsys, False, tx.check_dropout_run, None, run, preset="quick")


def test_no_flip_run(capsys, data, default_run):
    from e2e_course.data.augment import Augmenter
    from e2e_course.data.dataset import open_dataset
    from e2e_course.learn.checkpoint import load_model
    from e2e_course.learn.diagnose import predict_frames
    from e2e_course.learn.train import TrainConfig, prepare_indices, train
    root, ds = default_run, open_dataset(data)
    run = root / "exercise-no-flip"
    ask = {"data": data, "preset": "quick"}
    assert "prediction first" in verdict(capsys, False, tx.check_no_flip_run, None, 1.0, run, **ask)
    assert "no run in" in verdict(capsys, False, tx.check_no_flip_run, 1.0, 1.0, run, **ask)
    train(data, "pilotnet", root / "flipped", **FAST)
    assert "switch off the flip" in verdict(capsys, False, tx.check_no_flip_run, 1.0, 1.0, root / "flipped", **ask)
    train(data, "pilotnet", run, augment=Augmenter.for_view("heading", p_flip=0.0), **FAST)
    # the learner's measurement: mean predicted minus labelled steering on section 4's validation frames
    _, val_idx, _ = prepare_indices(ds, TrainConfig.from_preset("quick", seed=0))
    model, meta = load_model(run / "best.pt")
    bias = float((predict_frames(model, meta, ds, val_idx)[:, 0] - ds.controls[val_idx, 0]).mean())
    assert "now measure" in verdict(capsys, False, tx.check_no_flip_run, 2.0, None, run, **ask)
    out = verdict(capsys, True, tx.check_no_flip_run, 2.0, bias, run, **ask)
    assert "right: the run steers" in out and "you predicted +2.0" in out and "default PilotNet" in out
    miss = verdict(capsys, False, tx.check_no_flip_run, 2.0, bias + 5.0, run, **ask)
    assert "not this run's bias" in miss and f"{bias:+.1f}" not in miss and f"{bias:.1f}" not in miss


# -- notebook 04 ------------------------------------------------------------------------------------
def test_gain_and_cap(capsys):
    assert "right: course +100, -48; other reading +100, -36" in verdict(
        capsys, True, dx.check_gain_and_cap, (100, -48), (100, -36))
    assert "beyond full lock" in verdict(capsys, False, dx.check_gain_and_cap, (120, -48), (120, -36))
    assert "gain is 1.5" in verdict(capsys, False, dx.check_gain_and_cap, (80, -48), (80, -36))
    assert "never caps braking" in verdict(capsys, False, dx.check_gain_and_cap, (100, -36), (100, -36))
    assert "caps braking at -36 as well" in verdict(capsys, False, dx.check_gain_and_cap, (100, -48), (100, -48))
    assert "two pairs" in verdict(capsys, False, dx.check_gain_and_cap, None, None)


def eval_json(run, level, name, ttf, seeds=None):
    seeds = seeds or list(range(10_000, 10_000 + len(ttf)))
    rows = [{"seed": s, "time_to_failure_s": t, "failed": t < 10, "duration_s": 10.0,
             "autonomy_percent": 100.0 if t >= 10 else 40.0, "collisions": 0, "lane_departures": int(t < 10),
             "driver_failures": 0, "interventions": 0, "failures": int(t < 10)} for s, t in zip(seeds, ttf)]
    path = run / "eval" / level / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"level": level, "per_episode": rows}))


def test_gain_prediction_reads_the_learners_runs(capsys, tmp_path):
    from e2e_course.evaluation.stats import compare_runs
    eval_json(tmp_path, "cruise", "a", [10.0] * 10)
    eval_json(tmp_path, "cruise", "worse", [3.0] * 10)
    eval_json(tmp_path, "cruise", "other-seeds", [3.0] * 10, seeds=list(range(20_000, 20_010)))
    runs = [json.loads((tmp_path / "eval" / "cruise" / f"{n}.json").read_text()) for n in ("a", "worse")]
    diff = compare_runs(*runs, metric="autonomy_percent").differences["autonomy_percent"].difference.estimate
    assert diff < -1                                     # computed the way a learner would, from the two files
    right = verdict(capsys, True, dx.check_gain_prediction, 80, diff, "a", "worse", run=tmp_path)
    assert "right: worse is lower than a" in right and "your prediction of 80.0 %" in right
    miss = verdict(capsys, False, dx.check_gain_prediction, 80, diff + 5, "a", "worse", run=tmp_path)
    assert "compare_runs" in miss and f"{diff:.1f}" not in miss and f"{diff + 5:.1f}" not in miss
    assert "0..100" in verdict(capsys, False, dx.check_gain_prediction, 180, diff, "a", "worse", run=tmp_path)
    assert "0..100" in verdict(capsys, False, dx.check_gain_prediction, None, diff, "a", "worse", run=tmp_path)
    assert "different seeds" in verdict(capsys, False, dx.check_gain_prediction, 50, 0, "a", "other-seeds",
                                        run=tmp_path)
    assert "no result for b.json" in verdict(capsys, False, dx.check_gain_prediction, 50, 0, "a", "b", run=tmp_path)


def test_dagger_round(capsys):
    from e2e_course.drive.drivers.dagger import beta_schedule
    b = beta_schedule(2)
    assert "right: beta 0.25: about 250 of 1000" in verdict(capsys, True, dx.check_dagger_round, b, 1000 * b, 1000)
    assert "right" in verdict(capsys, True, dx.check_dagger_round, beta_schedule(1), 500, 1000, round_=1)
    misses = [verdict(capsys, False, dx.check_dagger_round, *args) for args in
              [(1 - b, 750, 1000), (0.5, 500, 1000), (b, 100, 1000), (b, 250, 750), (None, None, None)]]
    assert "whose controls" in misses[0] and "beta_schedule(i)" in misses[1] and "on average" in misses[2]
    assert "who labels" in misses[3] and "three numbers" in misses[4]
    for text in misses:                                  # a miss never gives the answer away
        assert "0.25" not in text and "250" not in text and "1000 frames" not in text


def test_checks_never_raise_on_odd_input(capsys):
    for fn, args in [(tx.check_throttle_baseline, (object(),)), (tx.check_head_parameters, ([1, 2],)),
                     (tx.check_time_to_reach, (float("nan"),)), (dx.check_gain_and_cap, ("ab", (1, 2, 3))),
                     (dx.check_dagger_round, (np.nan, "x", 3))]:
        assert fn(*args) is False
    capsys.readouterr()
