"""Checks for the exercises of notebook 02 (the crop, flipping, darkening, balancing).

Each ``check_*`` function takes the learner's answer, prints whether it is right (with a hint
when it is not) and returns True or False; none raises on a wrong or missing answer, so a
notebook runs from top to bottom before any exercise is done.
"""
from __future__ import annotations

from .answers import correct, integer, not_yet, number, pair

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


EXERCISE_PIXEL = (10, 50)          # exercise 2: (row, column) of the pixel to follow through flip


def flipped_pixel(view: str, pixel=EXERCISE_PIXEL) -> tuple[int, int]:
    """(row, column) where ``pixel`` of a ``view`` frame (dashcam 88x200, top-down 66x232) lands
    after :func:`~e2e_course.data.augment.flip` along the view's lateral axis."""
    import numpy as np

    from ..data.augment import flip, lateral_axis
    from ..sim.camera import Camera
    from ..sim.views import TOPDOWN_SHAPE
    cam = Camera()
    shape = (cam.height, cam.width, 3) if view == "dashcam" else TOPDOWN_SHAPE
    marker = np.zeros(shape, np.uint8)
    marker[pixel[0], pixel[1]] = 255
    mirrored, _ = flip(marker, np.zeros(2, np.float32), lateral_axis(view))
    row, col = np.argwhere(mirrored[..., 0])[0]
    return int(row), int(col)


def _whole_pair(x) -> tuple[int, int] | None:
    p = pair(x)
    if p is None or any(v != int(v) for v in p):
        return None
    return int(p[0]), int(p[1])


def check_flipped_pixel(dashcam_pixel, heading_pixel, pixel=EXERCISE_PIXEL) -> bool:
    """Exercise 2: where ``pixel`` (row, column) of a dashcam frame and of a top-down ``heading``
    frame lands after ``flip``, each as (row, column)."""
    d, h = _whole_pair(dashcam_pixel), _whole_pair(heading_pixel)
    if d is None or h is None:
        return not_yet("give two (row, column) pairs of whole numbers, one per view")
    want = {"dashcam": flipped_pixel("dashcam", pixel), "heading": flipped_pixel("heading", pixel)}
    if (d, h) == (want["dashcam"], want["heading"]):
        return correct("the dashcam mirrors its columns, the top-down frame its rows (its road runs to the "
                       "right): flip the wrong axis and the road ends up behind the car or the sky under it")
    for name, got in (("dashcam", d), ("heading", h)):
        if got == want[name]:
            continue
        if got == tuple(pixel):
            return not_yet(f"{name}: that is where the pixel started; flip mirrors one axis")
        if got[0] != pixel[0] and got[1] != pixel[1]:
            return not_yet(f"{name}: flip mirrors one axis only, the one across the car; the other coordinate stays")
        moved_axis = 0 if got[0] != pixel[0] else 1
        if moved_axis != (0 if want[name][0] != pixel[0] else 1):
            return not_yet(f"{name}: the wrong axis is mirrored: which image axis runs across the car in this view?")
        return not_yet(f"{name}: the right axis, the wrong place: on an axis of n pixels index i mirrors to n - 1 - i")
    return not_yet("mirror one axis per view: the one across the car")


def check_balanced_count(n, data=None, config=None, seed: int = 0) -> bool:
    """Exercise 3: how many frame indices ``balance`` returns for the dataset at ``data`` (default:
    the run folder's ``runs/<preset>/data``, which notebook 01 records) with ``config`` (default:
    histogram-bin balancing, ``BalanceConfig(hist_bins=21)``) and ``seed``."""
    from ..data.balance import BalanceConfig, balance_dataset
    count = integer(n)
    if count is None:
        return not_yet("give a whole number of frames: len(idx) for idx, report = balance_dataset(...)")
    ds = _learners_dataset(data)
    if ds is None:
        return False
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


EXERCISE_SCENE = {"vehicles_count": 20, "start_station": 300.0}   # exercise 4: section 2's instant, a shadow in view


def dusk_factor(seed: int = 0, scene=None, level: str = "lighting") -> float:
    """The ``darken`` factor whose frame matches the mean brightness, over the crop, of the same
    instant (``scene``, default :data:`EXERCISE_SCENE`, at ``seed``) rendered with the benchmark
    level ``level``'s light (dusk and shadows for ``lighting``)."""
    import numpy as np

    from ..data.preprocess import default_config
    from ..drive.backends.highway import HighwayBackend
    from ..sim.scenarios import LEVELS
    scene = EXERCISE_SCENE if scene is None else scene
    means = []
    for light in ({}, dict(LEVELS[level])):
        backend = HighwayBackend(scenario={**scene, **light})
        frame = backend.reset(seed=seed).frame
        backend.close()
        top, bottom, left, right = default_config(frame.shape, "dashcam").crop_box(frame.shape)
        means.append(float(np.mean(frame[top:bottom, left:right])))
    return means[1] / means[0]


def check_dusk_factor(factor, seed: int = 0, scene=None) -> bool:
    """Exercise 4: the ``darken`` factor that makes section 2's day frame (``scene`` at ``seed``)
    as bright, on average over the crop, as the same instant at the benchmark's ``lighting``
    level (dusk, shadows 0.5); tolerance 0.02."""
    f = number(factor)
    if f is None:
        return not_yet("give one number, the factor passed to darken(frame, controls, factor)")
    if f > 1:
        return not_yet("darken multiplies the brightness: a factor above 1 brightens")
    want = dusk_factor(seed, scene)
    if abs(f - want) <= 0.02:
        return correct(f"about {want:.2f}: the mean brightness ratio over the crop; but dusk also tints the light "
                       "orange and changes the sky, and the shadow darkens one band of road, not the whole "
                       "frame: a uniform darken only approximates it")
    return not_yet("render both (the scene of section 2 by day, and with the lighting level's settings, same "
                   "seed), take the mean of the cropped rows of each and divide")


# exercise 5 (predict, then measure): balancing with a lower turn threshold
EXERCISE_TURN_THRESHOLD = 0.15


def check_turn_threshold(predicted, measured, threshold: float = EXERCISE_TURN_THRESHOLD, data=None,
                         seed: int = 0) -> bool:
    """Exercise 5: the learner's prediction of how many frame indices ``balance_dataset`` keeps
    with ``BalanceConfig(turn_threshold=threshold)``, and the count measured by running it on the
    dataset at ``data`` (default the run folder's) with ``seed``. The measurement must match."""
    from ..data.balance import BalanceConfig, balance_dataset
    guess, count = integer(predicted), integer(measured)
    if guess is None:
        return not_yet("write your prediction first, a whole number of frames, before you run balance_dataset")
    if count is None:
        return not_yet("then measure: give len(idx) for idx, report = balance_dataset(ds, "
                       f"BalanceConfig(turn_threshold={threshold:g}), seed={seed})")
    ds = _learners_dataset(data)
    if ds is None:
        return False
    idx, report = balance_dataset(ds, BalanceConfig(turn_threshold=threshold), seed=seed)
    if count != len(idx):
        if count == len(balance_dataset(ds, BalanceConfig(), seed=seed)[0]):
            return not_yet(f"that is the default threshold's count; pass BalanceConfig(turn_threshold={threshold:g})")
        return not_yet(f"that is not what balance_dataset(ds, BalanceConfig(turn_threshold={threshold:g}), "
                       f"seed={seed}) returns: give len(idx) of its first result")
    turns = report.before["turn"]
    off = guess - len(idx)
    return correct(f"{len(idx)} frames: {', '.join(f'{s} -> {k}' for s, k in report.steps)}; {turns} frames of "
                   f"{len(ds)} pass |steering| > {threshold:g} and are doubled. Your prediction was "
                   + ("exact" if off == 0 else f"{abs(off)} {'over' if off > 0 else 'under'}")
                   + ": a lower threshold doubles more frames, so the turns' share grows")


def _learners_dataset(data):
    """The learner's dataset (default: the run folder's), or None after saying how to record one."""
    from ..data.dataset import DatasetError, open_dataset
    from ..notebook import run_folder, shown
    data = data if data is not None else run_folder() / "data"
    try:
        return open_dataset(data)
    except (DatasetError, OSError) as exc:
        not_yet(f"no dataset at {shown(data)} ({type(exc).__name__}): run notebook 01, or "
                "e2e_course.notebook.ensure_data(), first")
        return None
