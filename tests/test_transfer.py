"""Transfer learning offline: EfficientNet-Lite0's packaged ImageNet weights, the same augmentation
for every model, small checkpoints that rebuild their backbone and refuse other weights."""
import numpy as np
import pytest
import torch
from fakes import LearnableBackend, record_labelled

from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.learn.checkpoint import CheckpointError, load_checkpoint, load_model, save_checkpoint
from e2e_course.data.dataset import open_dataset
from e2e_course.drive.drivers.model import ModelDriver
from e2e_course.learn.features import Variant, cache_key
from e2e_course.learn.models import build_model
from e2e_course.data.preprocess import default_config
from e2e_course.learn.train import train

FAST = dict(preset="quick", batch_size=16, progress=False, log=None, patience=10)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return record_labelled(tmp_path_factory.mktemp("ds") / "lines", LearnableBackend, episodes=3, steps=14)


@pytest.fixture(scope="module")
def lite(data, tmp_path_factory):
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("runs")
    return train(data, "efficientnet_lite0", out / "lite", epochs=4, lr=3e-3, cache_dir=out / "cache", **FAST)


def test_efficientnet_head_trains_on_cached_features_of_every_variant(lite):
    assert lite.stopped == "completed" and lite.trainable_params < 2_000_000 < lite.frozen_params
    losses = [h["val_loss"] for h in lite.history]
    assert min(losses[1:]) < losses[0]                           # the validation loss falls
    assert lite.info["weights"]["pretrained"] and lite.info["weights"]["source"] == "package"
    assert "original: miss" in lite.info["feature_cache"] and "flip_dark: miss" in lite.info["feature_cache"]
    assert lite.info["preprocess"]["colour"] == "rgb" and lite.info["preprocess"]["mean"] == [127.0] * 3


def test_the_augmentations_each_model_saw_are_recorded(lite, data, tmp_path):
    meta = load_checkpoint(lite.best_checkpoint)["meta"]
    assert meta["augmentations"]["how"] == "cached feature variants"
    assert meta["augmentations"]["flip"] == 0.5 and meta["augmentations"]["dark"] == 0.3
    pilot = train(data, "pilotnet", tmp_path / "p", epochs=1, **FAST)
    seen = load_checkpoint(pilot.best_checkpoint)["meta"]["augmentations"]
    assert seen["how"] == "on the fly" and {k: seen[k] for k in ("flip", "dark", "dark_range")} == \
        {k: meta["augmentations"][k] for k in ("flip", "dark", "dark_range")}


def test_transfer_checkpoints_keep_the_head_and_rebuild_the_backbone(lite, tmp_path):
    obj = load_checkpoint(lite.best_checkpoint)
    assert all(k.startswith("head.") for k in obj["state_dict"])
    assert lite.best_checkpoint.stat().st_size < 10 * 1024 * 1024
    model, meta = load_model(lite.best_checkpoint)
    fresh = build_model("efficientnet_lite0")
    from e2e_course.learn.weights import load_backbone_weights
    load_backbone_weights(fresh)
    assert all(torch.equal(a, b) for a, b in zip(model.features.state_dict().values(),
                                                  fresh.features.state_dict().values()))
    # another backbone file than the one it was trained with is refused, naming both
    meta = dict(obj["meta"], backbone_weights={**obj["meta"]["backbone_weights"], "identity": "efficientnet-lite0:sha256:0000"})
    bad = save_checkpoint(tmp_path / "bad.pt", model, meta)
    with pytest.raises(CheckpointError, match="trained with weights efficientnet-lite0:sha256:0000"):
        load_model(bad)


def test_a_transfer_checkpoint_drives_through_the_model_driver(lite):
    driver = ModelDriver(lite.best_checkpoint)
    backend = HighwayBackend(scenario={"vehicles_count": 0}, view="heading")
    driver.reset(backend=backend)
    out = driver.act(backend.reset(seed=0))
    assert np.isfinite(driver.last_raw).all() and out.strategy == "model"


def test_the_cache_key_changes_with_backbone_crop_augmentation_and_weights(data):
    ds = open_dataset(data)
    base = dict(manifest_hash="m", n_frames=len(ds), preprocess=default_config(ds.frame_shape, "heading").to_dict(),
                weights_identity="w", variant=Variant("dark", axis=0))
    key = cache_key(**base)
    assert key == cache_key(**base)
    other_crop = default_config((88, 200, 3), "dashcam").to_dict()
    for change in ({"net": "efficientnet_lite0"}, {"preprocess": other_crop},
                   {"variant": Variant("dark", axis=0, dark_range=(0.2, 0.5))}, {"variant": Variant("dark", axis=1)},
                   {"weights_identity": "w2"}, {"variant": Variant("flip_dark", axis=0)}):
        assert cache_key(**{**base, **change}) != key, change
