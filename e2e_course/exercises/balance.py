"""Checks for the exercises of notebook 02 (the crop, flipping, darkening, balancing).

Each ``check_*`` function takes the learner's answer, prints whether it is right (with a hint
when it is not) and returns True or False; none raises on a wrong or missing answer, so a
notebook runs from top to bottom before any exercise is done.
"""
from __future__ import annotations

import math

from .answers import correct, integer, not_yet

EXERCISE_PITCH_DEG = 3.0          # exercise 1: a camera pitched less than the default 5.3 deg


def check_crop_rows(top, bottom, pitch_deg: float = EXERCISE_PITCH_DEG) -> bool:
    """Exercise 1: the rows ``top:bottom`` the course's crop keeps from a 200x88 dashcam frame
    whose camera is pitched ``pitch_deg`` down (everything else default): from 6 rows above the
    first all-ground row to the bottom of the frame."""
    from ..sim.camera import Camera
    t, b = integer(top), integer(bottom)
    if t is None or b is None:
        return not_yet("give two whole row numbers, e.g. check_crop_rows(22, 88)")
    cam = Camera(pitch_deg=pitch_deg)
    want_t, want_b = cam.crop_rows()
    if (t, b) == (want_t, want_b):
        return correct(f"rows {want_t}:{want_b}: the horizon is at cy - f tan(pitch) = {cam.horizon_row:.2f}, "
                             f"the first ground row {cam.first_ground_row}, minus 6 rows for the tops of far cars; "
                             f"{want_b - want_t} rows, stretched to 66 by the resize")
    if b != want_b:
        return not_yet("the crop keeps everything down to the last row of the 88-row frame (no bonnet)")
    if (t, b) == Camera().crop_rows():
        return not_yet(f"22:88 is the default camera's (5.3 deg); a camera pitched {pitch_deg:g} deg sees the "
                                  "horizon lower in the frame")
    if t in (want_t - 1, want_t + 1):
        return not_yet("one row off: the first ground row is floor(horizon) + 1, with the horizon at "
                                  "cy - f tan(pitch)")
    if t == cam.first_ground_row:
        return not_yet("keep 6 rows above the first ground row: far cars stick up above the horizon")
    return not_yet("f = 100 / tan(30 deg) px, cy = 43.5; horizon row = cy - f tan(pitch)")


def check_flip_axes(dashcam_axis, heading_axis) -> bool:
    """Exercise 2: the numpy axis ``flip`` mirrors for a dashcam frame and for a top-down
    ``heading`` frame (0 = rows, 1 = columns)."""
    from ..data.augment import lateral_axis
    d, h = integer(dashcam_axis), integer(heading_axis)
    if d is None or h is None:
        return not_yet("give two axes, each 0 (rows) or 1 (columns)")
    want = lateral_axis("dashcam"), lateral_axis("heading")
    if (d, h) == want:
        return correct("the car's left and right are the dashcam's columns but the top-down frame's rows "
                             "(its road runs to the right): flip the wrong one and the road ends up behind the car "
                             "or the sky under it")
    if (d, h) == want[::-1]:
        return not_yet("swapped: which image axis runs across the car in each view?")
    return not_yet("in the dashcam the road runs up the image; in the heading view it runs to the right")


def check_balanced_count(n, data=None, config=None, seed: int = 0) -> bool:
    """Exercise 3: how many frame indices ``balance`` returns for the dataset at ``data`` (default:
    the run folder's ``runs/<preset>/data``, which notebook 01 records) with ``config`` (default:
    histogram-bin balancing, ``BalanceConfig(hist_bins=21)``) and ``seed``."""
    from ..data.balance import BalanceConfig, balance_dataset
    from ..data.dataset import DatasetError, open_dataset
    from ..notebook import run_folder, shown
    count = integer(n)
    if count is None:
        return not_yet("give a whole number of frames: len(idx) for idx, report = balance_dataset(...)")
    data = data if data is not None else run_folder() / "data"
    try:
        ds = open_dataset(data)
    except (DatasetError, OSError) as exc:
        return not_yet(f"no dataset at {shown(data)} ({type(exc).__name__}): run notebook 01, or "
                                  "e2e_course.notebook.ensure_data(), first")
    config = config or BalanceConfig(hist_bins=21)
    idx, report = balance_dataset(ds, config, seed=seed)
    if count == len(idx):
        return correct(f"{len(idx)} of {len(ds)} frames: {', '.join(f'{s} -> {k}' for s, k in report.steps)}")
    if count == len(ds):
        return not_yet("that is the dataset before balancing")
    plain = len(balance_dataset(ds, BalanceConfig(), seed=seed)[0])
    if count == plain and config != BalanceConfig():
        return not_yet("that is the default balancing; the exercise adds hist_bins=21")
    return not_yet("balance_dataset(ds, BalanceConfig(hist_bins=21), seed=0) returns (idx, report); "
                              "report.steps lists the frames after each step")


def dusk_factor(seed: int = 0) -> float:
    """The ``darken`` factor whose frame matches the mean brightness of the pre-processed crop
    rendered at dusk, at the first frame of ``seed`` (the same instant rendered twice)."""
    import numpy as np

    from ..data.preprocess import default_config
    from ..drive.backends.highway import HighwayBackend
    means = []
    for lighting in ("day", "dusk"):
        backend = HighwayBackend(scenario={"lighting": lighting})
        frame = backend.reset(seed=seed).frame
        backend.close()
        top, bottom, left, right = default_config(frame.shape, "dashcam").crop_box(frame.shape)
        means.append(float(np.mean(frame[top:bottom, left:right])))
    return means[1] / means[0]


def check_dusk_factor(factor, seed: int = 0) -> bool:
    """Exercise 4: the ``darken`` factor that makes the day frame of ``seed`` as bright, on
    average over the crop, as the same instant rendered with ``lighting="dusk"``; tolerance 0.03."""
    f = None
    try:
        f = float(factor)
    except (TypeError, ValueError):
        pass
    if f is None or not math.isfinite(f):
        return not_yet("give one number, the factor passed to darken(frame, controls, factor)")
    want = dusk_factor(seed)
    if abs(f - want) <= 0.03:
        return correct(f"about {want:.2f}: the mean brightness ratio; but dusk also tints the light orange and "
                             "changes the sky, which a uniform darken cannot, so it is an approximation")
    if f > 1:
        return not_yet("darken multiplies the brightness: a factor above 1 brightens")
    return not_yet("render both (scenario lighting 'day' and 'dusk', same seed), take the mean of the "
                              "cropped rows of each and divide")
