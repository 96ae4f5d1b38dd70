"""The dashcam as the course's default view: frames, side cameras, the view recorded everywhere."""
import numpy as np
import pytest

from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.record.collect import collect
from e2e_course.record.config import CollectConfig
from e2e_course.record.expert import side_camera_label
from e2e_course.controls import Controls
from e2e_course.data.dataset import DatasetError, open_dataset
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.loop import run_episode
from e2e_course.sim.views import ViewError


def test_dashcam_frames_have_sky_above_and_road_below_and_repeat_per_seed():
    b = HighwayBackend(scenario={"vehicles_count": 8})
    first = b.reset(seed=3).frame
    assert first.shape == (88, 200, 3)
    sky, road = first[:20].astype(float), first[40:].astype(float)
    assert sky[..., 2].mean() > sky[..., 0].mean() + 30         # blue above the horizon
    assert abs(road[..., 0].mean() - road[..., 2].mean()) < 25   # grey asphalt below
    run_episode(b, ExpertDriver(), seed=7, duration=2)            # another episode in between
    assert np.array_equal(b.reset(seed=3).frame, first)


def test_side_camera_label_formula_and_sign():
    base = Controls(5.0, 20.0)
    right = side_camera_label(base, 1.0, speed=25.0)
    left = side_camera_label(base, -1.0, speed=25.0)
    expected = 100 * 5 * np.pi ** 2 / (2 * 0.05 * (25.0 * 2.0) ** 2)      # about 19.7 stick units per metre
    assert right.steering == pytest.approx(5.0 - expected) and left.steering == pytest.approx(5.0 + expected)
    assert right.throttle == left.throttle == 20.0
    assert side_camera_label(base, 1.0, speed=12.5).steering == pytest.approx(5.0 - 4 * expected)


def test_collect_with_side_cameras_records_the_same_instants_tagged(tmp_path):
    r = collect(tmp_path / "ds", CollectConfig.from_preset("quick", frames=60, seed=0, episode_seconds=5, side_cameras=1.0, workers=1, progress=False))
    ds = open_dataset(tmp_path / "ds")
    assert r.per_strategy["side_camera"] == 40 and len(ds) == 60
    side, centre = ds.strategies == "side_camera", ds.strategies != "side_camera"
    assert sorted(ds.meta["step"][side][:2]) == [0, 0]          # both side frames share step 0 ...
    assert ds.meta["step"][centre][0] == 0                       # ... with the centre frame
    k = np.flatnonzero(centre)[5]
    step = ds.meta["step"][k]
    pair = np.flatnonzero(side & (ds.meta["step"] == step))
    offsets = ds.meta["lateral_offset"][pair] - ds.meta["lateral_offset"][k]
    assert sorted(np.round(offsets, 5)) == [-1.0, 1.0]
    right = pair[np.argmax(offsets)]
    assert ds.controls[right, 0] < ds.controls[k, 0]             # seen from the right: steer left
    assert not np.array_equal(ds.frame(right), ds.frame(k))
    assert ds.manifest["settings"]["side_cameras_m"] == 1.0


def test_side_cameras_need_the_dashcam_and_views_do_not_mix_in_a_dataset(tmp_path):
    with pytest.raises(ViewError, match="side cameras need the dashcam"):
        HighwayBackend(view="heading", side_cameras=(-1.0, 1.0))
    collect(tmp_path / "ds", CollectConfig.from_preset("quick", frames=10, workers=1, progress=False))
    with pytest.raises(DatasetError, match="recorded with view 'dashcam', this recording uses 'heading'"):
        collect(tmp_path / "ds", CollectConfig.from_preset("quick", frames=20, view="heading", workers=1, progress=False))


def test_the_presets_side_cameras_are_the_default_and_0_or_a_top_down_view_turns_them_off(tmp_path):
    from dataclasses import replace

    from e2e_course.presets import PRESETS
    with_sides = replace(PRESETS["quick"], side_cameras_m=1.0, episode_seconds=2)
    assert with_sides.cameras == 3 and with_sides.collect_steps == with_sides.collect_frames // 3
    assert all(p.side_cameras_m is None for p in PRESETS.values())       # the paper's centre camera
    assert PRESETS["quick"].cameras == 1 and PRESETS["quick"].collect_steps == PRESETS["quick"].collect_frames
    counts = {}
    for name, kw in {"default": {}, "off": {"side_cameras": 0}, "heading": {"view": "heading"}}.items():
        collect(tmp_path / name, CollectConfig.from_preset(with_sides, frames=30, workers=1, **kw, progress=False))
        m = open_dataset(tmp_path / name).manifest
        counts[name] = (m["counts"]["per_strategy"].get("side_camera", 0), m["settings"]["side_cameras_m"])
    assert counts == {"default": (20, 1.0), "off": (0, None), "heading": (0, None)}
