"""The exercise checks of notebooks 00, 01 and 02: right answers pass, wrong or missing ones get a
hint, none raises."""
from pathlib import Path

import pytest

from e2e_course.exercises import balance as bal
from e2e_course.exercises import collect as col
from e2e_course.exercises import overview as ov

SAMPLE = Path(__file__).resolve().parents[1] / "datasets" / "sample"


def verdict(capsys, ok, fn, *args, **kwargs):
    assert fn(*args, **kwargs) is ok
    return capsys.readouterr().out


# -- notebook 00 ------------------------------------------------------------------------------
def test_start_lanes(capsys):
    truth = ov.start_lanes(range(1, 4))
    assert set(truth.values()) <= {0, 1, 2, 3}
    assert "right: start lanes" in verdict(capsys, True, ov.check_start_lanes, [truth[s] for s in range(1, 4)],
                                           range(1, 4))
    assert "right" in verdict(capsys, True, ov.check_start_lanes, truth, range(1, 4))
    wrong = [(truth[1] + 1) % 4, truth[2], truth[3]]
    out = verdict(capsys, False, ov.check_start_lanes, wrong, range(1, 4))
    assert "1 of the 3 seeds start elsewhere" in out and str(truth[1]) not in out.replace("1 of the 3", "")
    assert "give 3 lane numbers" in verdict(capsys, False, ov.check_start_lanes, None, range(1, 4))
    assert "give 6 lane numbers, one per seed [1, 2, 3, 4, 5, 6]" in verdict(capsys, False, ov.check_start_lanes, [])


def test_steady_speeds(capsys):
    from e2e_course.sim.env import DRAG, ENGINE_ACC
    v23 = (ENGINE_ACC * 23 / 60 / DRAG) ** 0.5          # as a learner solves pedal_acceleration(23, v) = 0
    assert ov.steady_speed(23) == pytest.approx(v23)
    assert ov.steady_speed(60) == 40.0                   # sqrt(4 / 0.0025) = 40, highway-env's top speed too
    assert "right: 24.8 m/s and 40 m/s" in verdict(capsys, True, ov.check_steady_speeds, round(v23, 1), 40)
    misses = [((613.3, 1600), "square root"), ((24.8, 48.99), "for 60"), ((30, 40), "drag"),
              (("fast", None), "give two speeds")]
    for args, hint in misses:
        out = verdict(capsys, False, ov.check_steady_speeds, *args)
        assert hint in out and "24.8" not in out.replace("24.8, 48.99", "")


def test_constant_failure(capsys):
    seconds, kind = ov.constant_failure_time(1)
    assert seconds is not None and 0 < seconds < 60 and kind
    assert "right: no skill" in verdict(capsys, True, ov.check_constant_failure, {1: seconds + 0.1})
    out = verdict(capsys, False, ov.check_constant_failure, {1: seconds + 2})
    assert "seed(s) [1]" in out and f"{seconds:.1f}" not in out
    assert "seed(s) [1]" in verdict(capsys, False, ov.check_constant_failure, {1: None})
    shown, _ = ov.constant_failure_time(0)
    assert "choose other seeds" in verdict(capsys, False, ov.check_constant_failure, {0: shown})
    assert "give a dict" in verdict(capsys, False, ov.check_constant_failure, [1, 2])


# -- notebook 01 ------------------------------------------------------------------------------
def test_failure_limits(capsys):
    from e2e_course.report.figures import lane_limits
    right = {0: (-1.75, 2.75), 1: (-2.75, 2.75), 2: (-2.75, 1.75)}
    assert right == {k: lane_limits(k, 3, 3.5) for k in range(3)}
    assert "right: {0: (-1.75, 2.75)" in verdict(capsys, True, col.check_failure_limits, right)
    misses = [({k: (-2.75, 2.75) for k in range(3)}, "outer lane"), ({k: (-1.75, 1.75) for k in range(3)}, "road edge"),
              ({k: (1.75, 2.75) for k in range(3)}, "negative"), ({k: (-1, 1) for k in range(3)}, "section 3"),
              ({0: (-1, 1)}, "one (left, right) pair")]
    for answer, hint in misses:
        out = verdict(capsys, False, col.check_failure_limits, answer)
        assert hint in out and "1.75" not in out and "2.75" not in out
    four = {0: (-2.0, 3.0), 1: (-3.0, 3.0), 2: (-3.0, 3.0), 3: (-3.0, 2.0)}
    assert "right" in verdict(capsys, True, col.check_failure_limits, four, lanes=4, width=4.0)


def test_projection(capsys):
    assert "right: (87.8, 35.7)" in verdict(capsys, True, col.check_projection, (87.8, 35.7))
    assert "swap" in verdict(capsys, False, col.check_projection, (35.7, 87.8))
    assert "LEFT" in verdict(capsys, False, col.check_projection, (111.2, 35.7))
    assert "pitched" in verdict(capsys, False, col.check_projection, (87.8, 51.7))
    assert "ahead of the car centre" in verdict(capsys, False, col.check_projection, (127.9, 67.3), point=(6.0, 1.0, 0.0))
    assert "give (u, v)" in verdict(capsys, False, col.check_projection, "centre")
    assert "right" in verdict(capsys, True, col.check_projection, (117.2, 39.9), point=(20.0, 2.0, 0.0))


def test_side_label(capsys):
    assert "right: -15.42" in verdict(capsys, True, col.check_side_label, -15.4)
    assert "sign" in verdict(capsys, False, col.check_side_label, 15.4)
    assert "25 m/s" in verdict(capsys, False, col.check_side_label, -9.87)
    assert "curvature" in verdict(capsys, False, col.check_side_label, -40)
    assert "one number" in verdict(capsys, False, col.check_side_label, None)


def test_frame_address(capsys, tmp_path):
    import numpy as np

    from e2e_course import CollectConfig, collect, open_dataset
    folder = tmp_path / "data"
    collect(folder, CollectConfig.from_preset("quick", frames=180, episode_seconds=4.0, seed=0, workers=1,
                                                 progress=False))
    ds = open_dataset(folder)
    fps = ds.manifest["fps"]
    # as a learner would: the shard whose frames are episode 1's, and the row 2 s in
    names = [s.name for s in ds.shards if (s.meta["episode"] == 1).any()]
    assert len(names) == 1
    shard = next(s for s in ds.shards if s.name == names[0])
    row = int(np.flatnonzero(shard.meta["step"] == round(2.0 * fps))[0])
    assert "right" in verdict(capsys, True, col.check_frame_address, (names[0], row), folder, seconds=2.0)
    other = next(s.name for s in ds.shards if s.name != names[0])
    misses = [((other, row), "another shard"), ((names[0], row + 1), "the right shard"),
              (("shard-x", row), "not in manifest"), ("shard", "give (shard name, row)")]
    for answer, hint in misses:
        out = verdict(capsys, False, col.check_frame_address, answer, folder, seconds=2.0)
        assert hint in out and names[0] not in out and f"{row}" not in out.replace(f"{row + 1}", "")
    assert "no frame 60 s into episode 1" in verdict(capsys, False, col.check_frame_address, (names[0], 0),
                                                     folder, seconds=60.0)
    assert "not a folder" in verdict(capsys, False, col.check_frame_address, (names[0], 0), tmp_path / "none")


# -- notebook 02 ------------------------------------------------------------------------------
def test_crop_rows(capsys):
    assert "right: rows 29:88" in verdict(capsys, True, bal.check_crop_rows, 29, 88)
    assert "right: rows 22:88" in verdict(capsys, True, bal.check_crop_rows, 22, 88, pitch_deg=5.3)
    assert "default camera" in verdict(capsys, False, bal.check_crop_rows, 22, 88)
    assert "6 rows" in verdict(capsys, False, bal.check_crop_rows, 35, 88)
    assert "one row off" in verdict(capsys, False, bal.check_crop_rows, 30, 88)
    assert "last row" in verdict(capsys, False, bal.check_crop_rows, 29, 80)
    assert "two whole row numbers" in verdict(capsys, False, bal.check_crop_rows, "top", None)


def test_flipped_pixel(capsys):
    import numpy as np

    from e2e_course.data.augment import flip, lateral_axis
    # the learner's way: mark the pixel in a frame of each view, flip it, find the mark
    where = {}
    for view, shape in (("dashcam", (88, 200, 3)), ("heading", (66, 232, 3))):
        frame = np.zeros(shape, np.uint8)
        frame[10, 50] = 255
        where[view] = tuple(int(v) for v in np.argwhere(flip(frame, np.zeros(2), lateral_axis(view))[0][..., 0])[0])
    right = verdict(capsys, True, bal.check_flipped_pixel, where["dashcam"], where["heading"])
    assert right.startswith("right:")
    misses = [verdict(capsys, False, bal.check_flipped_pixel, (55, 50), where["heading"]),        # wrong axis
              verdict(capsys, False, bal.check_flipped_pixel, (10, 150), where["heading"]),       # n - i
              verdict(capsys, False, bal.check_flipped_pixel, where["dashcam"], (10, 50)),        # not moved
              verdict(capsys, False, bal.check_flipped_pixel, where["dashcam"], (55, 181))]       # both axes
    assert "wrong axis" in misses[0] and "n - 1 - i" in misses[1] and "started" in misses[2] and "one axis" in misses[3]
    assert "two (row, column) pairs" in verdict(capsys, False, bal.check_flipped_pixel, None, (1, 2))
    for out in misses:
        assert all(str(v) not in out for v in (*where["dashcam"], *where["heading"]) if v not in (10, 50, 1))


def test_balanced_count(capsys):
    from e2e_course.data.balance import BalanceConfig, balance_dataset
    from e2e_course.data.dataset import open_dataset
    ds = open_dataset(SAMPLE)
    n = len(balance_dataset(ds, BalanceConfig(hist_bins=21), seed=0)[0])
    plain = len(balance_dataset(ds, BalanceConfig(), seed=0)[0])
    assert f"right: {n} of {len(ds)} frames" in verdict(capsys, True, bal.check_balanced_count, n, SAMPLE)
    assert "before balancing" in verdict(capsys, False, bal.check_balanced_count, len(ds), SAMPLE)
    if plain != n:
        assert "default balancing" in verdict(capsys, False, bal.check_balanced_count, plain, SAMPLE)
    assert "whole number" in verdict(capsys, False, bal.check_balanced_count, "many", SAMPLE)


def test_balanced_count_without_data(capsys, tmp_path):
    out = verdict(capsys, False, bal.check_balanced_count, 10, tmp_path / "missing")
    assert "run notebook 01" in out and str(tmp_path) not in out


def test_dusk_factor(capsys):
    import numpy as np

    from e2e_course.data.preprocess import default_config
    from e2e_course.drive.backends.highway import HighwayBackend
    # the learner's way: render section 2's instant by day and at the lighting level, divide the crops' means
    means = []
    for light in ({}, {"lighting": "dusk", "shadows": 0.5}):
        backend = HighwayBackend(scenario={"vehicles_count": 20, "start_station": 300.0, **light})
        frame = backend.reset(seed=0).frame
        backend.close()
        top, bottom, left, right = default_config(frame.shape, "dashcam").crop_box(frame.shape)
        means.append(frame[top:bottom, left:right].mean())
    want = means[1] / means[0]
    assert 0.2 < want < 0.9 and abs(want - bal.dusk_factor()) < 1e-9
    assert "right: about" in verdict(capsys, True, bal.check_dusk_factor, round(want, 2))
    assert "brightens" in verdict(capsys, False, bal.check_dusk_factor, 1.5)
    miss = verdict(capsys, False, bal.check_dusk_factor, want - 0.2)
    assert "mean of the cropped rows" in miss and f"{want:.2f}" not in miss
    assert "one number" in verdict(capsys, False, bal.check_dusk_factor, None)


def test_turn_threshold_prediction(capsys):
    from e2e_course.data.balance import BalanceConfig, balance_dataset
    from e2e_course.data.dataset import open_dataset
    ds = open_dataset(SAMPLE)
    n = len(balance_dataset(ds, BalanceConfig(turn_threshold=0.15), seed=0)[0])
    out = verdict(capsys, True, bal.check_turn_threshold, n + 7, n, data=SAMPLE)
    assert f"right: {n} frames" in out and "7 over" in out
    assert "exact" in verdict(capsys, True, bal.check_turn_threshold, n, n, data=SAMPLE)
    plain = len(balance_dataset(ds, BalanceConfig(), seed=0)[0])
    misses = [verdict(capsys, False, bal.check_turn_threshold, n, n + 3, data=SAMPLE)]
    if plain != n:
        misses.append(verdict(capsys, False, bal.check_turn_threshold, n, plain, data=SAMPLE))
        assert "default threshold" in misses[-1]
    assert "prediction first" in verdict(capsys, False, bal.check_turn_threshold, None, n, data=SAMPLE)
    assert "then measure" in verdict(capsys, False, bal.check_turn_threshold, 10, "many", data=SAMPLE)
    assert "run notebook 01" in verdict(capsys, False, bal.check_turn_threshold, 10, 10, data=SAMPLE / "missing")
    assert all(str(n) not in m for m in misses)
