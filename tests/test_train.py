import json

import pytest
import torch
from fakes import LearnableBackend, record_labelled

import e2e_course.learn.train as train_mod
from e2e_course import cli
from e2e_course.learn.checkpoint import CheckpointError, load_checkpoint, load_model
from e2e_course.data.balance import BalanceConfig
from e2e_course.data.dataset import DatasetError
from e2e_course.learn.models import vgg19_features
from e2e_course.data.preprocess import PreprocessConfig, preprocess
from e2e_course.learn.train import TrainError, train
from e2e_course.learn.weights import WeightsMissing, random_init

pytestmark = pytest.mark.filterwarnings("ignore::e2e_course.learn.weights.RandomInitWarning")


def make_dataset(root, episodes, steps):
    return record_labelled(root, LearnableBackend, episodes, steps)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("ds") / "lines", episodes=4, steps=25)


FAST = dict(preset="quick", batch_size=32, progress=False, log=None)


def test_pilotnet_learns_and_writes_the_run(data, tmp_path):
    r = train(data, "pilotnet", tmp_path / "run", epochs=4, patience=10, **FAST)
    losses = [h["train_loss"] for h in r.history]
    assert r.stopped == "completed" and len(r.history) == 4
    assert losses[-1] < losses[0] and min(h["val_loss"] for h in r.history) < r.history[0]["val_loss"]
    assert {p.name for p in (tmp_path / "run").iterdir()} == {"best.pt", "last.pt", "history.json", "history.csv"}
    csv = (tmp_path / "run" / "history.csv").read_text().splitlines()
    assert csv[0].startswith("epoch,train_loss,val_loss,val_rmse_steering,val_rmse_throttle") and len(csv) == 5
    hist = json.loads((tmp_path / "run" / "history.json").read_text())
    assert hist["info"]["trainable_params"] == 252_236 and hist["info"]["preprocess"]["colour"] == "yuv"
    row = r.history[-1]
    # RMSE in paper units is consistent with the normalised MSE
    assert row["val_loss"] == pytest.approx(((row["val_rmse_steering"] / 100) ** 2
                                             + (row["val_rmse_throttle"] / 60) ** 2) / 2, rel=1e-6)
    # the best checkpoint drives: its own pre-processing, same numbers as the trained model
    model, meta = load_model(r.best_checkpoint)
    assert meta["epoch"] == r.best_epoch and meta["val_loss"] == pytest.approx(r.best_val_loss)
    assert meta["frame_shape"] == [66, 232, 3] and meta["backend"] == "highway"
    from e2e_course.data.dataset import open_dataset
    frame = open_dataset(data).frame(0)
    with torch.no_grad():
        y = model(preprocess(frame, PreprocessConfig.from_dict(meta["preprocess"]))[None])
    assert y.shape == (1, 2) and torch.isfinite(y).all()


def test_resume_matches_an_uninterrupted_run(data, tmp_path):
    full = train(data, "pilotnet", tmp_path / "full", epochs=3, patience=10, **FAST)
    part = train(data, "pilotnet", tmp_path / "part", epochs=2, patience=10, **FAST)
    assert len(part.history) == 2
    with pytest.raises(TrainError, match="already holds a run"):
        train(data, "pilotnet", tmp_path / "part", epochs=3, **FAST)
    resumed = train(data, "pilotnet", tmp_path / "part", epochs=3, patience=10, resume=True, **FAST)
    assert [h["epoch"] for h in resumed.history] == [1, 2, 3]
    for a, b in zip(full.history, resumed.history):
        assert a["val_loss"] == pytest.approx(b["val_loss"], rel=1e-4)
    a, b = load_checkpoint(full.last_checkpoint), load_checkpoint(resumed.last_checkpoint)
    for k in a["state_dict"]:
        torch.testing.assert_close(a["state_dict"][k], b["state_dict"][k], rtol=1e-4, atol=1e-5)
    # nothing left to do: resuming a finished run trains no more epochs
    again = train(data, "pilotnet", tmp_path / "part", epochs=3, resume=True, **FAST)
    assert len(again.history) == 3


def test_resume_refuses_another_model_or_preprocessing(data, tmp_path):
    train(data, "pilotnet", tmp_path / "run", epochs=1, **FAST)
    with pytest.raises(CheckpointError, match="pre-processing differs .*colour"):
        train(data, "pilotnet", tmp_path / "run", epochs=2, resume=True, colour="rgb", **FAST)
    with pytest.raises(CheckpointError, match="pilotnet model, not vgg19"):
        train(data, "vgg19", tmp_path / "run", epochs=2, resume=True, allow_random_init=True, **FAST)


def test_non_finite_loss_stops_and_keeps_the_last_good_checkpoint(data, tmp_path, monkeypatch):
    train(data, "pilotnet", tmp_path / "run", epochs=1, **FAST)
    before = (tmp_path / "run" / "last.pt").read_bytes()
    monkeypatch.setattr(train_mod.F, "mse_loss", lambda p, y: (p.sum() * float("nan")))
    logs = []
    r = train(data, "pilotnet", tmp_path / "run", epochs=3, resume=True, **{**FAST, "log": logs.append})
    assert r.stopped == "non_finite_loss" and len(r.history) == 1
    assert any("STOPPED: loss became nan at batch 0" in m and "epoch 2" in m for m in logs)
    assert (tmp_path / "run" / "last.pt").read_bytes() == before
    assert load_checkpoint(tmp_path / "run" / "best.pt")["meta"]["epoch"] == 1


def test_bad_dataset_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="not a dataset"):
        train(tmp_path / "empty", "pilotnet", tmp_path / "run", **FAST)
    assert not (tmp_path / "run").exists()


def test_vgg19_head_on_cached_features(tmp_path, monkeypatch):
    small = make_dataset(tmp_path / "small", episodes=2, steps=6)
    kw = dict(FAST, epochs=2, allow_random_init=True, cache_dir=tmp_path / "cache", patience=10)
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty_torch_home"))
    with pytest.raises(WeightsMissing, match="ImageNet weights for VGG-19"):
        train(small, "vgg19", tmp_path / "refused", **{**kw, "allow_random_init": False})
    assert not (tmp_path / "refused").exists()
    r = train(small, "vgg19", tmp_path / "vgg", **kw)
    assert r.stopped == "completed" and r.frozen_params == 20_024_384 and r.feature_seconds > 0
    assert r.info["preprocess"]["colour"] == "rgb_imagenet" and r.info["weights"]["source"] == "random-init"
    model, meta = load_model(r.best_checkpoint)
    assert meta["weights"] == "vgg19:random-init:seed=0" and meta["weights_pretrained"] is False
    # the frozen conv layers are exactly the initial ones after training
    ref = vgg19_features()
    random_init(ref, seed=0)
    for k, v in ref.state_dict().items():
        assert torch.equal(model.features.state_dict()[k], v), k
    # a second run reuses the cached features
    r2 = train(small, "vgg19", tmp_path / "vgg2", **kw)
    assert r2.feature_seconds == 0 and "original: hit" in r2.info["feature_cache"]
    assert r2.history[-1]["val_loss"] == pytest.approx(r.history[-1]["val_loss"], rel=1e-5)
    # other balancing (a round's new mix) trains on other frames of the same pool: still every hit
    r3 = train(small, "vgg19", tmp_path / "vgg3", **kw, balance=BalanceConfig(drop_straight=1.0))
    assert r3.info["train_frames"] < r.info["train_frames"]
    assert r3.feature_seconds == 0 and "miss" not in r3.info["feature_cache"]


def test_cli_train(data, tmp_path, capsys):
    args = ["train", "--data", str(data), "--model", "pilotnet", "--out", str(tmp_path / "cli"),
            "--epochs", "1", "--batch-size", "64", "--preset", "quick", "--no-progress"]
    assert cli.main(args) == 0
    assert "best checkpoint" in capsys.readouterr().out
    assert cli.main(args) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert cli.main(args[:-1] + ["--resume", "--epochs", "2", "--no-progress"]) == 0
    assert load_checkpoint(tmp_path / "cli" / "last.pt")["meta"]["epoch"] == 2


def test_a_warm_start_begins_from_the_checkpoints_weights(data, tmp_path):
    first = train(data, "pilotnet", tmp_path / "first", epochs=2, patience=10, **FAST)
    still = train(data, "pilotnet", tmp_path / "still", epochs=1, lr=0.0, init=first.best_checkpoint, **FAST)   # a Path
    a, b = (load_checkpoint(r.best_checkpoint)["state_dict"] for r in (first, still))
    weights = [k for k in a if "running" not in k and "num_batches" not in k]     # BatchNorm's statistics still move
    assert weights and all(torch.equal(a[k], b[k]) for k in weights)            # lr 0: not one weight moved
    fresh = train(data, "pilotnet", tmp_path / "fresh", epochs=1, lr=0.0, **FAST)
    assert not all(torch.equal(a[k], load_checkpoint(fresh.best_checkpoint)["state_dict"][k]) for k in weights)
    assert json.loads((tmp_path / "still" / "history.json").read_text())["info"]["train_config"]["init"] == \
        str(first.best_checkpoint)
    with pytest.raises(CheckpointError, match="pre-processing differs .*colour"):
        train(data, "pilotnet", tmp_path / "rgb", epochs=1, colour="rgb", init=str(first.best_checkpoint), **FAST)
    with pytest.raises(CheckpointError, match="no such checkpoint file"):
        train(data, "pilotnet", tmp_path / "none", epochs=1, init=str(tmp_path / "missing.pt"), **FAST)
