"""PNG-encoded frame shards: lossless, smaller, read like raw ones, resumed in their own encoding."""
import numpy as np
import pytest

from e2e_course.record.config import CollectConfig
from e2e_course.record.collect import collect
from e2e_course.data.dataset import DatasetError, open_dataset
from e2e_course.record.recorder import DatasetRecorder


def test_png_frames_are_the_raw_frames_and_smaller(tmp_path):
    raw = collect(tmp_path / "raw", CollectConfig.from_preset("quick", frames=60, seed=0, episode_seconds=3, workers=1, progress=False))
    png = collect(tmp_path / "png", CollectConfig.from_preset("quick", frames=60, seed=0, episode_seconds=3, frame_encoding="png", workers=1, progress=False))
    a, b = open_dataset(tmp_path / "raw"), open_dataset(tmp_path / "png")
    assert raw.frames == png.frames == len(a) == len(b) == 60
    assert b.manifest["frame_encoding"] == "png" and a.manifest["frame_encoding"] == "raw"
    np.testing.assert_array_equal(a.frames_at(range(60)), b.frames_at(range(60)))     # lossless
    np.testing.assert_array_equal(a.controls, b.controls)
    size = lambda root: sum(p.stat().st_size for p in (root / "shards").iterdir())    # noqa: E731
    assert size(tmp_path / "png") * 3 < size(tmp_path / "raw")
    more = collect(tmp_path / "png", CollectConfig.from_preset("quick", frames=90, seed=0, episode_seconds=3, workers=1, progress=False))
    assert more.new_frames == 30 and len(open_dataset(tmp_path / "png")) == 90        # resumed as PNG


def test_an_encoding_other_than_the_datasets_is_refused(tmp_path):
    collect(tmp_path / "ds", CollectConfig.from_preset("quick", frames=20, episode_seconds=3, workers=1, progress=False))
    with pytest.raises(DatasetError, match="holds raw frames, this recording asks for png"):
        collect(tmp_path / "ds", CollectConfig.from_preset("quick", frames=40, frame_encoding="png", workers=1, progress=False))
    with pytest.raises(DatasetError, match="frame encoding must be one of raw, png"):
        DatasetRecorder(tmp_path / "new", (4, 4, 3), "highway", 10.0, frame_encoding="jpeg")
