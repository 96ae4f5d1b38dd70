import numpy as np
import pytest
import torch
from fakes import NoiseBackend, record_labelled
from torch import nn

from e2e_course.data.augment import flip
from e2e_course.data.dataset import open_dataset
from e2e_course.learn.features import (
    Backbone,
    CacheSettings,
    FeatureCacheError,
    Variant,
    apply_variant,
    cached_features,
    compute_features,
    variant_labels,
)
from e2e_course.data.preprocess import config_for_dataset


def record(root, episodes, steps=5):
    return open_dataset(record_labelled(root, NoiseBackend, episodes, steps))


def stand_in():
    """A cheap module with VGG-19's output shape at 66x200 (512 x 2 x 6)."""
    torch.manual_seed(0)
    return nn.Sequential(nn.AdaptiveAvgPool2d((2, 6)), nn.Conv2d(3, 512, 1)).eval()


def features(ds, cfg, weights, cache_dir, variants=("original", "flip"), augment_indices=None, progress=False,
             log=None):
    """cached_features of the stand-in backbone with ``weights`` as its identity."""
    return cached_features(ds, Backbone(stand_in(), weights), cfg, variants=variants, augment_indices=augment_indices,
                           settings=CacheSettings(cache_dir, progress=progress, log=log))


@pytest.fixture
def ds(tmp_path):
    return record(tmp_path / "ds", episodes=2)


def test_hit_after_miss_and_values(ds, tmp_path):
    cfg, logs = config_for_dataset(ds), []
    a = features(ds, cfg, "w1", cache_dir=tmp_path / "c", progress=False, log=logs.append)
    assert a.hits == {"original": False, "flip": False} and a.seconds > 0
    b = features(ds, cfg, "w1", cache_dir=tmp_path / "c", progress=False, log=logs.append)
    assert b.all_hit and b.seconds == 0
    assert "original: miss (computed)" in logs[0] and logs[1] == "feature cache original: hit, flip: hit"
    assert b.arrays["original"].shape == (len(ds), 512, 2, 6) and b.arrays["original"].dtype == np.float16
    np.testing.assert_array_equal(a.arrays["flip"], b.arrays["flip"])
    # the flip variant holds the features of the flipped frames
    frames = ds.frames_at([0, 1])
    flipped = np.stack([flip(f, np.zeros(2, np.float32), axis=0)[0] for f in frames])
    np.testing.assert_array_equal(apply_variant(frames, "flip", 0), flipped)
    direct = compute_features(lambda i: flipped[i], [0, 1], stand_in(), cfg, Variant("original", axis=0),
                              CacheSettings(progress=False))
    np.testing.assert_array_equal(b.arrays["flip"][:2], direct)
    assert not np.array_equal(b.arrays["flip"][:2], b.arrays["original"][:2])


def test_invalidation(ds, tmp_path):
    c, cfg = tmp_path / "c", config_for_dataset(ds)
    kw = dict(variants=("original",), cache_dir=c, progress=False, log=None)
    base = features(ds, cfg, "w1", **kw)
    assert not features(ds, config_for_dataset(ds, colour="rgb_imagenet"), "w1", **kw).all_hit
    assert not features(ds, cfg, "w2", **kw).all_hit
    assert features(ds, cfg, "w1", **kw).all_hit
    grown = record(ds.root, episodes=1)      # the dataset changes: more frames, new manifest
    again = features(grown, cfg, "w1", **kw)
    assert not again.all_hit and len(again.arrays["original"]) == len(grown) > len(ds)
    # a damaged cache file is recomputed, not trusted
    base.paths["original"].write_bytes(b"broken")
    logs = []
    fixed = features(ds, cfg, "w1", variants=("original",), cache_dir=c, progress=False,
                            log=logs.append)
    assert not fixed.all_hit and "unreadable" in logs[0]


def test_augmented_variants_for_training_frames_only(ds, tmp_path):
    cfg, train = config_for_dataset(ds), np.array([1, 3, 3, 5])
    fs = features(ds, cfg, "w1", cache_dir=tmp_path, augment_indices=train, progress=False, log=None)
    assert fs.arrays["original"].shape[0] == len(ds) and fs.arrays["flip"].shape[0] == 3
    full = features(ds, cfg, "w1", cache_dir=tmp_path / "full", progress=False, log=None)
    np.testing.assert_array_equal(fs.get("flip", [3, 5, 1]), full.get("flip", [3, 5, 1]))
    with pytest.raises(FeatureCacheError, match="computed for 3 frames only"):
        fs.rows("flip", [0])
    # the same subset again is a hit; another subset is a miss for the augmented variant only
    again = features(ds, cfg, "w1", cache_dir=tmp_path, augment_indices=train, progress=False, log=None)
    other = features(ds, cfg, "w1", cache_dir=tmp_path, augment_indices=[2], progress=False, log=None)
    assert again.all_hit and other.hits == {"original": True, "flip": False}


def test_variant_labels_and_errors(ds, tmp_path):
    y = np.array([[0.5, 0.2]], np.float32)
    np.testing.assert_array_equal(variant_labels(y, "flip_dark"), y * [[-1, 1]])
    np.testing.assert_array_equal(variant_labels(y, "dark"), y)
    with pytest.raises(FeatureCacheError, match="unknown feature variant 'mirror'"):
        features(ds, config_for_dataset(ds), "w", variants=("mirror",), cache_dir=tmp_path,
                        log=None)


def test_a_dataset_of_two_folders_caches_each_folder_on_its_own(tmp_path):
    from e2e_course.data.dataset import open_dataset
    a, b = record(tmp_path / "a", 2), record(tmp_path / "b", 2)
    cfg, c = config_for_dataset(a), tmp_path / "c"
    alone = features(a, cfg, "w", cache_dir=c, progress=False, log=None)
    both = open_dataset([a.root, b.root])
    train = np.array([1, 3, 11, 14])                    # two frames of each folder (a has 10 frames)
    fs = features(both, cfg, "w", cache_dir=c, augment_indices=train, progress=False, log=None)
    assert fs.arrays["original"].shape[0] == len(both)
    np.testing.assert_array_equal(fs.arrays["original"][:len(a)], alone.arrays["original"])
    np.testing.assert_array_equal(fs.get("flip", [11, 14]), features(b, cfg, "w", cache_dir=c, augment_indices=[1, 4], progress=False, log=None).arrays["flip"])
    again = features(both, cfg, "w", cache_dir=c, augment_indices=train, progress=False, log=None)
    assert again.all_hit
