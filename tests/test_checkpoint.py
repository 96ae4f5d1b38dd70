import pytest
import torch

from e2e_course.learn.checkpoint import (
    REQUIRED,
    CheckpointError,
    dataset_hash,
    load_checkpoint,
    load_model,
    make_meta,
    save_checkpoint,
    seal,
)
from e2e_course.learn.models import build_model
from e2e_course.data.preprocess import PreprocessConfig

PRE = PreprocessConfig(left=32).to_dict()


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(0)
    model = build_model("pilotnet", activation="relu")
    meta = make_meta(model, PRE, "abc123", epoch=3, val_loss=0.25, weights=None)
    path = save_checkpoint(tmp_path / "best.pt", model, meta, train_state={"history": [{"epoch": 3}]})
    return model, path


def test_round_trip_and_metadata(saved):
    model, path = saved
    loaded, meta = load_model(path)
    x = torch.randn(2, 3, 66, 200)
    model.eval()
    assert torch.equal(loaded(x), model(x))
    assert not loaded.training
    assert meta["model_kind"] == "pilotnet" and meta["model_config"]["activation"] == "relu"
    assert meta["label_scale"] == {"steering": 100.0, "throttle": 60.0}
    assert meta["epoch"] == 3 and meta["val_loss"] == 0.25 and meta["dataset_hash"] == "abc123"
    assert PreprocessConfig.from_dict(meta["preprocess"]) == PreprocessConfig(left=32)
    assert set(REQUIRED) <= set(meta)
    assert load_checkpoint(path)["train_state"]["history"] == [{"epoch": 3}]


def test_mismatch_errors(saved):
    _, path = saved
    with pytest.raises(CheckpointError, match="pilotnet model, not vgg19"):
        load_model(path, model_kind="vgg19")
    other = PreprocessConfig(left=32, colour="rgb_imagenet").to_dict()
    with pytest.raises(CheckpointError, match="pre-processing differs .*colour"):
        load_model(path, preprocess=other)
    load_model(path, model_kind="pilotnet", preprocess=PRE)


def test_missing_field_and_wrong_weights(tmp_path, saved):
    model, path = saved
    obj = load_checkpoint(path)
    del obj["meta"]["preprocess"]
    torch.save(seal(obj), tmp_path / "nopre.pt")
    with pytest.raises(CheckpointError, match="missing field.*preprocess"):
        load_model(tmp_path / "nopre.pt")
    obj = load_checkpoint(path)
    obj["meta"]["model_config"]["normalize"] = "none"   # weights still hold the BatchNorm
    torch.save(seal(obj), tmp_path / "mismatch.pt")
    with pytest.raises(CheckpointError, match="weights do not fit a pilotnet"):
        load_model(tmp_path / "mismatch.pt")
    torch.save({"state_dict": {}}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not an e2e_course checkpoint"):
        load_model(tmp_path / "foreign.pt")


def test_corrupt_files(tmp_path, saved):
    _, path = saved
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="garbage.pt: not a checkpoint"):
        load_model(tmp_path / "garbage.pt")
    data = path.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="cut.pt: corrupt or truncated"):
        load_model(tmp_path / "cut.pt")
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_model(tmp_path / "absent.pt")


def test_failed_save_keeps_the_old_file(saved):
    model, path = saved
    before = path.read_bytes()
    with pytest.raises(CheckpointError, match="lacks"):
        save_checkpoint(path, model, {"model_kind": "pilotnet"})
    assert path.read_bytes() == before
    assert [p.name for p in path.parent.iterdir()] == ["best.pt"]   # no temp file left


def test_dataset_hash_ignores_timestamps():
    m = {"shards": [{"name": "a", "frames": 3}], "updated": "2026-01-01", "backend": "highway"}
    assert dataset_hash(m) == dataset_hash({**m, "updated": "2027-01-01"})
    assert dataset_hash(m) != dataset_hash({**m, "shards": [{"name": "a", "frames": 4}]})
