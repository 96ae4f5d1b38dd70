"""Checks for the exercises of notebook 01 (the failure rule, the camera) and of its appendix,
notebook 07 (the dataset's shards and manifest, side cameras).

Each ``check_*`` function takes the learner's answer, prints whether it is right (with a hint
when it is not) and returns True or False; none raises on a wrong or missing answer, so a
notebook runs from top to bottom before any exercise is done.
"""
from __future__ import annotations

from .answers import correct, integer, not_yet, number, pair

EXERCISE_POINT = (30.0, -2.0, 0.0)      # exercise 2: a ground point, car frame (m): ahead, right, up


def check_failure_limits(limits, lanes: int = 3, width: float = 3.5, car_width: float = 2.0) -> bool:
    """Exercise 1: ``{lane: (left, right)}``, the lateral offsets (m from the lane centre, + right)
    at which the failure rule fires in every lane of a road with ``lanes`` lanes of ``width`` m
    (default: the benchmark's ``unseen`` level, 3 lanes of 3.5 m) for a ``car_width`` m car."""
    from ..report.figures import lane_limits
    if not isinstance(limits, dict) or set(limits) != set(range(lanes)):
        return not_yet(f"give a dict with one (left, right) pair for each lane 0..{lanes - 1}")
    given = {k: pair(v) for k, v in limits.items()}
    if any(v is None for v in given.values()):
        return not_yet("each lane needs two numbers: (left, right), left negative")
    want = {k: lane_limits(k, lanes, width, car_width) for k in range(lanes)}
    if all(abs(given[k][0] - want[k][0]) <= 0.01 and abs(given[k][1] - want[k][1]) <= 0.01 for k in want):
        return correct(f"{ {k: tuple(round(x, 2) for x in v) for k, v in want.items()} }: inside the road "
                             "the whole car must be past the marking, (width + car)/2; at the road edge its "
                             "centre leaving the road, width/2, comes first")
    if any(given[k][0] > 0 or given[k][1] < 0 for k in given):
        return not_yet("left of the centre is negative, right positive: (left, right) = (-a, +b)")
    inner = (width + car_width) / 2
    if all(abs(given[k][0] + inner) <= 0.01 and abs(given[k][1] - inner) <= 0.01 for k in given):
        return not_yet("(width + car)/2 is right between lanes, but in an outer lane the car is off "
                                  "the road before its whole body is past the edge line")
    if all(abs(given[k][0] + width / 2) <= 0.01 and abs(given[k][1] - width / 2) <= 0.01 for k in given):
        return not_yet("width/2 is the road edge; between two lanes the rule waits until the whole car "
                                  "is past the marking")
    return not_yet("read the rule's two parts in section 3, both measured from the assigned lane's centre: "
                   "which one fires first towards a neighbouring lane, and which towards the road's edge?")


def check_projection(pixel, point=EXERCISE_POINT) -> bool:
    """Exercise 2: the pixel (u = column, v = row) at which the default dashcam sees ``point``
    (car frame, m: ahead, right, up); tolerance half a pixel."""
    from ..sim.camera import Camera
    cam = Camera()
    uv = pair(pixel)
    if uv is None:
        return not_yet("give (u, v): the column and the row, two numbers")
    u, v = _pixel(cam, point)
    got_u, got_v = uv
    if abs(got_u - u) <= 0.5 and abs(got_v - v) <= 0.5:
        return correct(f"({u:.1f}, {v:.1f}): u = cx + f x/z, v = cy + f y/z with f = {cam.focal_px:.1f} px, "
                             f"(cx, cy) = ({cam.cx}, {cam.cy})")
    if abs(got_u - v) <= 0.5 and abs(got_v - u) <= 0.5:
        return not_yet("u is the column (across), v the row (down): swap them")
    if abs(got_u - (2 * cam.cx - u)) <= 0.5:
        return not_yet("negative y is to the LEFT of the car: the point is left of the image centre")
    if abs(got_v - _pixel(Camera(pitch_deg=0.0), point)[1]) <= 0.5:
        return not_yet(f"the camera is pitched {cam.pitch_deg} deg down: rotate the point into the camera "
                                  "frame (Camera.rotation) before dividing by the depth")
    if abs(got_u - _pixel(Camera(forward_offset_m=0.0), point)[0]) <= 0.5 \
            and abs(got_v - _pixel(Camera(forward_offset_m=0.0), point)[1]) <= 0.5:
        return not_yet(f"the camera sits {cam.forward_offset_m} m ahead of the car centre: subtract it first")
    return not_yet("camera coordinates: x = right, y = down, z = depth; then u = cx + f x/z, v = cy + f y/z")


def _pixel(cam, point) -> tuple[float, float]:
    uv, _ = cam.project([point])
    return float(uv[0, 0]), float(uv[0, 1])


def check_side_label(correction, shift_m: float = 0.5, speed: float = 20.0) -> bool:
    """Exercise 3: the steering correction (paper units) that ``side_camera_label`` adds for a
    camera ``shift_m`` m to the right of the car at ``speed`` m/s; tolerance 0.2."""
    from ..controls import Controls
    from ..record.expert import side_camera_label
    c = number(correction)
    if c is None:
        return not_yet("give one number in steering units (-100..100)")
    want = side_camera_label(Controls(0.0, 0.0), shift_m, speed).steering
    if abs(c - want) <= 0.2:
        return correct(f"{want:+.2f}: -100 x 5 m x pi^2 x d / (2 x 0.05 rad x (v x 2 s)^2); a camera to the "
                             "right sees the car too far right, so its label steers left")
    if abs(c + want) <= 0.2:
        return not_yet("right sign convention: the right camera's view says 'too far right', so steer left")
    if abs(c - side_camera_label(Controls(0.0, 0.0), shift_m, 25.0).steering) <= 0.2:
        return not_yet(f"that is the correction at 25 m/s; this car drives {speed:g} m/s")
    return not_yet("the path y(x) = d/2 (1 + cos(pi x / L)), L = v x 2 s, starts with curvature "
                              "pi^2 d / (2 L^2); wheel angle = 5 m x curvature; full stick = 0.05 rad = 100")


def frame_at(ds, episode: int, seconds: float) -> int | None:
    """Global index of the frame recorded ``seconds`` simulated seconds into ``episode``, or None."""
    import numpy as np
    step = round(seconds * float(ds.manifest["fps"]))
    rows = np.flatnonzero((ds.meta["episode"] == episode) & (ds.meta["step"] == step))
    return int(rows[0]) if len(rows) else None


def check_frame_address(address, data=None, episode: int = 1, seconds: float = 5.0) -> bool:
    """Notebook 07, exercise 1: ``(shard name, row)`` of the frame recorded ``seconds`` simulated
    seconds into ``episode`` (its step 0 at 0 s), in the dataset in ``data`` (default: the run
    folder's ``data``)."""
    from ..data.dataset import DatasetError, open_dataset
    from ..notebook import run_folder
    try:
        ds = open_dataset(run_folder() / "data" if data is None else data)
    except DatasetError as exc:
        return not_yet(f"{exc}")
    i = frame_at(ds, episode, seconds)
    if i is None:
        return not_yet(f"this dataset holds no frame {seconds:g} s into episode {episode}: record more")
    try:
        name, row = address
    except (TypeError, ValueError):
        return not_yet("give (shard name, row): the name as in manifest['shards'][k]['name'], the row a "
                       "whole number counted from 0 inside that shard")
    shard, want_row = ds.locate(i)
    if str(name) not in [entry["name"] for entry in ds.manifest["shards"]]:
        return not_yet("that name is not in manifest['shards']: copy a shard's 'name' field")
    if str(name) != shard.name:
        return not_yet(f"another shard: which shard's frames have meta['episode'] == {episode}? (when an "
                       "episode ends, the recorder merges its one-second chunks into one shard)")
    if integer(row) != want_row:
        return not_yet("the right shard; now the row: which step is recorded that many simulated seconds "
                       "in (the manifest's fps), and at which row of the shard does the episode start?")
    return correct(f"{shard.name}[{want_row}]: one shard per finished episode, its rows the episode's steps; "
                   "DrivingDataset reads the shards in the manifest's order")
