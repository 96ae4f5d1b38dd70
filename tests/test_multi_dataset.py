"""Datasets of many folders read as one: agreement checked, episodes kept apart, split across them."""
from dataclasses import replace

import numpy as np
import pytest
from fakes import DriftBackend, PatternBackend, WavyDriver, record_wavy

from e2e_course.data.loader import FrameDataset, split_by_episode
from e2e_course.data.dataset import DatasetError, open_dataset
from e2e_course.drive.loop import run_episode
from e2e_course.record.recorder import DatasetRecorder


def test_two_folders_read_as_one_with_distinct_episodes(tmp_path):
    a, b = record_wavy(tmp_path / "a", episodes=3, steps=5), record_wavy(tmp_path / "b", episodes=2, steps=4)
    ds = open_dataset([a, b])
    assert len(ds) == 3 * 5 + 2 * 4 and ds.roots == [a, b]
    assert sorted(set(ds.episodes.tolist())) == [0, 1, 2, 3, 4]
    np.testing.assert_array_equal(ds.frame(15), open_dataset(b).frame(0))
    assert ds.manifest["counts"]["frames"] == 23 and ds.manifest["settings"]["parts"] == [str(a), str(b)]
    split = split_by_episode(ds, val_fraction=0.4, seed=0)
    assert not set(ds.episodes[split.train]) & set(ds.episodes[split.val])
    fd = FrameDataset(ds, split.train)
    import pickle
    assert len(pickle.loads(pickle.dumps(fd))) == len(split.train)       # workers reopen every folder


def test_globs_expand_in_order(tmp_path):
    for name in ("r1", "r2"):
        record_wavy(tmp_path / name / "data", episodes=2, steps=3)
    ds = open_dataset(str(tmp_path / "r*" / "data"))
    assert [p.parent.name for p in ds.roots] == ["r1", "r2"] and len(ds) == 12
    with pytest.raises(DatasetError, match="no dataset folder matches"):
        open_dataset(str(tmp_path / "nothing*"))


def test_folders_of_another_view_or_frame_shape_do_not_mix(tmp_path):
    a = record_wavy(tmp_path / "a", episodes=2, steps=3)
    rec = DatasetRecorder(tmp_path / "b", PatternBackend.frame_shape, "highway", 15.0, extra={"view": "dashcam"})
    run_episode(PatternBackend(), WavyDriver(), [rec], seed=0, max_steps=3)
    rec.close()
    with pytest.raises(DatasetError, match="view 'dashcam' differs from 'heading'"):
        open_dataset([a, tmp_path / "b"])
    rec = DatasetRecorder(tmp_path / "c", DriftBackend.frame_shape, "highway", 10.0)
    run_episode(DriftBackend(), WavyDriver(), [rec], seed=0, max_steps=3)
    rec.close()
    with pytest.raises(DatasetError, match="frame_shape"):
        open_dataset([a, tmp_path / "c"])


def test_split_folders_keeps_validation_and_trains_on_every_added_frame(tmp_path):
    from e2e_course.learn.train import TrainConfig, prepare_indices
    a, b = record_wavy(tmp_path / "a", episodes=4, steps=6), record_wavy(tmp_path / "b", episodes=3, steps=5)
    cfg = TrainConfig(train_frames=10, val_frames=5, balance=None, seed=3)
    alone_train, alone_val, _ = prepare_indices(open_dataset(a), cfg)
    both = open_dataset([a, b])
    np.testing.assert_array_equal(both.folder_of_frames(), [0] * 24 + [1] * 15)
    train, val, _ = prepare_indices(both, replace(cfg, split_folders=1))
    np.testing.assert_array_equal(val, alone_val)                      # the same validation frames
    np.testing.assert_array_equal(train, np.concatenate([alone_train, np.arange(24, 39)]))   # + all of b
    mixed_train, mixed_val, _ = prepare_indices(both, cfg)              # without it b is split and capped too
    assert len(mixed_train) == 10 and len(np.setdiff1d(np.arange(24, 39), mixed_train)) > 0
