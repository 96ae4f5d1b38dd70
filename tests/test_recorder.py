import json

import numpy as np
import pytest
from fakes import DriftBackend

from e2e_course.controls import Controls
from e2e_course.data.dataset import FRAME_TAGS, DatasetError, open_dataset
from e2e_course.drive.drivers import ConstantDriver, DriverOutput
from e2e_course.drive.loop import run_episode
from e2e_course.record.recorder import DatasetRecorder


def record(out, steps, episode=0, seed=0, **kw):
    b = DriftBackend()
    rec = DatasetRecorder(out, b.frame_shape, b.name, b.fps, **kw)
    run_episode(b, ConstantDriver(5, 20), [rec], seed=seed, episode=episode, max_steps=steps)
    rec.close()
    return rec


def test_frames_labels_and_manifest_counts(tmp_path):
    record(tmp_path / "ds", 25)
    ds = open_dataset(tmp_path / "ds")
    assert len(ds) == 25 and ds.frame_shape == (6, 8, 3)
    assert ds.frames_at([0, 24]).shape == (2, 6, 8, 3) and ds.frame(3)[0, 0, 0] == 3
    assert np.allclose(ds.controls, [5, 20]) and ds.controls.dtype == np.float32
    assert list(ds.meta["step"]) == list(range(25)) and set(ds.strategies) == {"model"}
    m = ds.manifest
    assert m["counts"] == {"frames": 25, "per_strategy": {"model": 25}}
    assert m["episodes"][0]["frames"] == 25 and m["seeds"] == [0] and m["backend"] == "highway"
    # compacted into one shard, no chunk or temp files left behind
    files = sorted(p.name for p in (tmp_path / "ds" / "shards").iterdir())
    assert len(files) == 3 and all(f.startswith("shard-") for f in files)


def test_label_differs_from_executed_when_the_driver_says_so(tmp_path):
    class Drifter(ConstantDriver):
        def act(self, obs):
            return DriverOutput(Controls(8, 10), strategy="recovery", label=Controls(-12, 10))
    b = DriftBackend()
    rec = DatasetRecorder(tmp_path / "d", b.frame_shape, b.name, b.fps)
    run_episode(b, Drifter(), [rec], max_steps=5)
    ds = open_dataset(tmp_path / "d")
    assert np.allclose(ds.controls[:, 0], -12) and np.allclose(ds.meta["executed_steering"], 8)
    assert set(ds.meta["strategy"]) == {FRAME_TAGS.index("recovery")}


def test_crash_loses_at_most_one_flush_and_resume_appends(tmp_path):
    out = tmp_path / "ds"
    b = DriftBackend()
    rec = DatasetRecorder(out, b.frame_shape, b.name, b.fps, flush_seconds=1.0)   # flush every 10 frames

    class Crash(ConstantDriver):
        def act(self, obs):
            if obs.status.time >= 2.5 - 1e-9:
                raise KeyboardInterrupt
            return super().act(obs)
    with pytest.raises(KeyboardInterrupt):
        # episode_end still runs (finally), so the crash is simulated harder: no episode_end
        rec.episode_end = lambda summary: None
        run_episode(b, Crash(), [rec], seed=3, max_steps=100)
    ds = open_dataset(out)
    assert len(ds) == 20                     # 25 steps driven, the last 5 not yet flushed
    assert len(list((out / "shards").glob("chunk-*.frames.npy"))) == 2
    (out / "shards" / ".chunk-x.frames.npy.123.tmp").write_bytes(b"half")   # a crash mid-write
    rec2 = record(out, 7, episode=1, seed=4)
    ds = open_dataset(out)
    assert len(ds) == 27 and sorted(set(ds.episodes)) == [0, 1]
    assert rec2.manifest["seeds"] == [3, 4]
    assert not list((out / "shards").glob("*.tmp"))
    assert not list((out / "shards").glob("chunk-*"))      # the crashed run's chunks were compacted too
    assert list(ds.meta["step"][:20]) == list(range(20))


def test_existing_dataset_with_other_frame_size_is_refused_and_kept(tmp_path):
    out = tmp_path / "ds"
    record(out, 5)
    before = (out / "manifest.json").read_text()
    with pytest.raises(DatasetError, match="frame_shape"):
        DatasetRecorder(out, (66, 200, 3), "highway", 15)
    with pytest.raises(DatasetError, match="backend"):
        DatasetRecorder(out, (6, 8, 3), "gta", 15)
    assert (out / "manifest.json").read_text() == before


def test_refuses_foreign_or_unwritable_folders(tmp_path):
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "thesis.txt").write_text("precious")
    with pytest.raises(DatasetError, match="not empty"):
        DatasetRecorder(tmp_path / "notes", (6, 8, 3), "highway", 15)
    (tmp_path / "file").write_text("x")
    with pytest.raises(DatasetError, match="cannot be written|not a folder"):
        DatasetRecorder(tmp_path / "file" / "sub", (6, 8, 3), "highway", 15)
    assert (tmp_path / "notes" / "thesis.txt").read_text() == "precious"


def test_reader_names_the_corrupt_file(tmp_path):
    out = tmp_path / "ds"
    record(out, 12)
    frames = next((out / "shards").glob("*.frames.npy"))
    frames.write_bytes(frames.read_bytes()[:200])
    with pytest.raises(DatasetError, match=frames.name):
        open_dataset(out)
    (out / "manifest.json").write_text("{not json")
    with pytest.raises(DatasetError, match="corrupt manifest"):
        open_dataset(out)
    with pytest.raises(DatasetError, match="not a dataset"):
        open_dataset(tmp_path)


def test_reader_rejects_out_of_range_labels(tmp_path):
    out = tmp_path / "ds"
    record(out, 12)
    path = next((out / "shards").glob("*.controls.npy"))
    c = np.load(path)
    c[7, 1] = np.nan
    np.save(path, c)
    with pytest.raises(DatasetError, match="index 7"):
        open_dataset(out)


def test_manifest_is_plain_json_with_units(tmp_path):
    record(tmp_path / "ds", 3)
    m = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert m["schema_version"] == 1 and "throttle" in m["units"] and m["frame_dtype"] == "uint8"
    assert m["package_version"] and m["collisions"] == 0 and m["unintended_lane_departures"] == 0

