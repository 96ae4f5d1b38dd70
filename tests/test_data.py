import json
import pickle

import numpy as np
import pytest
import torch
from fakes import record_wavy

from e2e_course.data.augment import Augmenter
from e2e_course.data.balance import (
    BalanceConfig,
    BalanceError,
    balance_dataset,
    dataset_balance_report,
)
from e2e_course.data.loader import (
    DataError,
    FrameDataset,
    LoaderSettings,
    make_loader,
    split_by_episode,
    split_by_frame,
)
from e2e_course.data.dataset import open_dataset
from e2e_course.data.preprocess import (
    PreprocessConfig,
    PreprocessError,
    default_config,
    preprocess,
)

SHAPE = (66, 232, 3)


def make_dataset(root, episodes=6, steps=20):
    return open_dataset(record_wavy(root, episodes, steps))


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("data") / "ds")


def test_episode_split_shares_no_episode(ds):
    split = split_by_episode(ds, val_fraction=0.3, seed=1)
    assert len(split.train) + len(split.val) == len(ds)
    assert not set(ds.episodes[split.train]) & set(ds.episodes[split.val])
    assert abs(len(split.val) / len(ds) - 0.3) < 0.2
    again = split_by_episode(ds, val_fraction=0.3, seed=1)
    assert np.array_equal(split.val, again.val)
    # the paper's 70,000 : 15,000 is the default ratio
    default = split_by_episode(ds)
    assert 0 < len(default.val) < len(ds)


def test_frame_split_leaks_episodes(ds):
    split = split_by_frame(ds, val_fraction=0.3, seed=0)
    assert len(split.train) + len(split.val) == len(ds)
    assert set(ds.episodes[split.train]) & set(ds.episodes[split.val])


def test_split_errors(ds):
    with pytest.raises(DataError, match="val_fraction"):
        split_by_episode(ds, val_fraction=0.0)
    one_episode = np.flatnonzero(ds.episodes == 0)
    with pytest.raises(DataError, match="at least 2 episodes"):
        split_by_episode(ds, val_fraction=0.2, indices=one_episode)
    with pytest.raises(DataError, match="no frames"):
        FrameDataset(ds, indices=[])


def test_training_path_equals_driving_path(ds):
    config = default_config(ds.frame_shape, "heading")
    fd = FrameDataset(ds, config=config)
    for i in (0, 7, len(ds) - 1):
        x, y = fd[i]
        assert x.shape == (3, 66, 200) and x.dtype == torch.float32
        assert torch.equal(x, preprocess(ds.frame(i), config))
        s, t = ds.controls[i]
        assert torch.allclose(y, torch.tensor([s / 100, t / 60]))


def test_augmented_items_keep_label_consistency(ds):
    fd = FrameDataset(ds, config=default_config(SHAPE, "heading"), augment=Augmenter(p_flip=1.0, p_darken=0.0))
    x, y = fd[3]
    s, t = ds.controls[3]
    assert torch.allclose(y, torch.tensor([-s / 100, t / 60]))
    flipped = np.ascontiguousarray(ds.frame(3)[::-1])
    assert torch.equal(x, preprocess(flipped, fd.config))


def test_loader_batches_and_pickles(ds):
    fd = FrameDataset(ds, indices=np.arange(10), augment=Augmenter())
    clone = pickle.loads(pickle.dumps(fd))
    assert clone._ds is None and torch.equal(clone[2][1], fd[2][1])
    loader = make_loader(fd, batch_size=4, shuffle=True, seed=0)
    x, y = next(iter(loader))
    assert x.shape == (4, 3, 66, 200) and y.shape == (4, 2)
    first = [b[1] for b in make_loader(ds, np.arange(10), batch_size=4, seed=3)]
    second = [b[1] for b in make_loader(ds, np.arange(10), batch_size=4, seed=3)]
    assert all(torch.equal(a, b) for a, b in zip(first, second))


def test_spawn_worker_loader(ds):
    loader = make_loader(ds, np.arange(8), batch_size=4, shuffle=False, settings=LoaderSettings(num_workers=1))
    assert loader.multiprocessing_context.get_start_method() == "spawn"
    ys = torch.cat([y for _, y in loader])
    assert torch.allclose(ys, torch.from_numpy(ds.controls[:8] / np.array([100, 60], np.float32)))


def test_crop_outside_frame_fails_at_construction(ds):
    with pytest.raises(PreprocessError, match="top/bottom/left/right"):
        FrameDataset(ds, config=PreprocessConfig(left=300))


def test_bad_label_is_named_by_shard_and_index(ds, tmp_path):
    bad = make_dataset(tmp_path / "bad", episodes=2, steps=5)
    bad.controls[3, 0] = np.nan          # as if a duck-typed source had produced it
    with pytest.raises(DataError, match=r"shard.*index \d+ \(frame 3\).*NaN"):
        FrameDataset(bad)


def test_wrong_frame_shape_in_shard_is_named(tmp_path):
    bad = make_dataset(tmp_path / "shape", episodes=2, steps=5)
    manifest = json.loads((bad.root / "manifest.json").read_text())
    name = manifest["shards"][0]["name"]
    np.save(bad.root / "shards" / f"{name}.frames.npy", np.zeros((5, 66, 200, 3), np.uint8))
    with pytest.raises(ValueError, match=name):
        FrameDataset(bad.root)


def test_balance_on_dataset_and_report(ds):
    idx, report = balance_dataset(ds, BalanceConfig(), seed=0)
    assert report.before["frames"] == len(ds) and report.after["frames"] == len(idx)
    turns = np.abs(ds.controls[:, 0]) > 30
    assert np.isin(np.flatnonzero(turns), idx).all()
    text = dataset_balance_report(ds)
    assert "before" in text and "after" in text and "#" in text
    with pytest.raises(BalanceError, match="target_mix"):
        balance_dataset(ds, BalanceConfig(target_mix={"human": 1.0}))
