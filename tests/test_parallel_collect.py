"""collect with workers: one dataset layout for one process and many, disjoint seeds, resumable with
any worker count, checked options, side cameras that do not depend on observer order."""
import numpy as np
import pytest

from e2e_course.cli import main
from e2e_course.data.dataset import DatasetError, open_dataset
from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.loop import run_episode
from e2e_course.presets import MAX_WORKERS, default_workers
from e2e_course.record.collect import collect
from e2e_course.record.config import CollectConfig
from e2e_course.record.expert import SideCameraRecorder
from e2e_course.record.recorder import DatasetRecorder


def quick(**kw):
    return CollectConfig.from_preset("quick", progress=False, **{"episode_seconds": 3, **kw})


def test_one_layout_that_two_workers_write_and_one_or_three_resume(tmp_path):
    out = tmp_path / "ds"
    r = collect(out, quick(frames=90, workers=2))
    ds = open_dataset(out)
    assert r.frames == len(ds) == 90 and ds.roots == [out]
    assert sorted(e["episode"] for e in ds.manifest["episodes"]) == [0, 1]
    assert sorted(ds.manifest["seeds"]) == [0, 1]                      # worker k drives seeds k, k + 2, ...
    assert "workers/" not in (out / "manifest.json").read_text()
    again = collect(out, quick(frames=120, workers=1))
    assert again.frames == 120 and again.new_frames == 30
    more = collect(out, quick(frames=150, workers=3))
    ds = open_dataset(out)
    assert more.new_frames == 30 and len(ds) == 150
    episodes = [e["episode"] for e in ds.manifest["episodes"]]
    seeds = ds.manifest["seeds"]
    assert len(set(episodes)) == len(episodes) and len(set(seeds)) == len(seeds)
    assert len(set(ds.episodes.tolist())) == len(episodes)            # episodes stay distinct
    per_episode = {e["episode"]: e["frames"] for e in ds.manifest["episodes"]}
    assert sum(per_episode.values()) == 150
    assert sorted((out / "shards").iterdir()) == sorted(p for s in ds.manifest["shards"]
                                                        for p in (out / "shards").glob(f"{s['name']}.*"))


def test_default_workers_are_one_per_core_up_to_four():
    assert 1 <= default_workers() <= MAX_WORKERS == 4
    assert CollectConfig.from_preset("quick").workers == default_workers()


def test_a_recorder_this_process_left_open_is_taken_over(tmp_path):
    stale = DatasetRecorder(tmp_path / "ds", (4, 4, 3), "highway", 10.0)      # a notebook cell that stopped
    DatasetRecorder(tmp_path / "ds", (4, 4, 3), "highway", 10.0).close()
    assert not stale._lock.lock.is_locked


@pytest.mark.parametrize("option, value, wanted", [
    ("--frames", "0", "argument --frames: must be a whole number in [1, "),
    ("--workers", "0", "argument --workers: must be a whole number in [1, 64], got '0'"),
    ("--workers", "500", "argument --workers: must be a whole number in [1, 64], got '500'"),
    ("--seed", "-1", "argument --seed: must be a whole number in [0, 2147483647], got '-1'"),
    ("--side-cameras", "5", "argument --side-cameras: must be a number in [0, 2], got '5'"),
    ("--side-cameras", "nan", "argument --side-cameras: must be a number in [0, 2], got 'nan'"),
    ("--mix", "50,50,50", "sum to 150, expected 100"),
])
def test_numeric_options_are_range_checked_before_anything_is_written(tmp_path, capsys, option, value, wanted):
    out = tmp_path / "ds"
    try:
        code = main(["collect", "--out", str(out), "--preset", "quick", option, value])
    except SystemExit as exit_:                     # argparse's range types stop it while parsing
        code = exit_.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and wanted in err[0], err
    assert not out.exists()


def test_config_settings_are_checked_and_named():
    with pytest.raises(DatasetError, match="episode_seconds must be a positive number of seconds, got -2"):
        quick(episode_seconds=-2)
    with pytest.raises(DatasetError, match="unknown setting 'frame'"):
        CollectConfig.from_preset("quick", frame=10)
    with pytest.raises(DatasetError, match="--side-cameras needs --view dashcam"):
        quick(side_cameras=1.0, view="heading")


def test_side_camera_frames_do_not_depend_on_the_observer_order(tmp_path):
    rows = {}
    for order in ("recorder first", "side cameras first"):
        backend = HighwayBackend(scenario={"vehicles_count": 4}, side_cameras=(-1.0, 1.0))
        rec = DatasetRecorder(tmp_path / order, backend.frame_shape, backend.name, backend.fps)
        observers = [rec, SideCameraRecorder(rec)]
        run_episode(backend, ExpertDriver(mix="100,0,0", seed=0), observers[::-1] if "side" in order else observers,
                    seed=0, max_steps=12)
        rec.close()
        backend.close()
        ds = open_dataset(tmp_path / order)
        key = np.lexsort((ds.meta["lateral_offset"], ds.meta["strategy"], ds.meta["step"]))
        rows[order] = (ds.meta[key], ds.controls[key])
    a, b = rows.values()
    assert len(a[0]) == 36 and np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
