"""Dashcam frames drawn in a render process: the same frames as in the simulator's process, errors reported."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.record.collect import collect
from e2e_course.controls import Controls
from e2e_course.data.dataset import open_dataset
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.loop import Observer, run_episode
from e2e_course.sim.render_process import PendingFrame, RenderProcessError
from fakes import wait_until_gone

SCENE = {"vehicles_count": 25, "cut_in_rate": 6.0, "lighting": "dusk", "shadows": 0.5}


class Frames(Observer):
    def __init__(self):
        self.frames, self.sides = [], []

    def step(self, obs, decision, next_obs):
        self.frames.append(np.asarray(obs.frame).copy())
        self.sides.append([np.asarray(f).copy() for f in obs.status.extra.get("side_frames", {}).values()])


def drive(render, side_cameras=(), seconds=6.0):
    backend = HighwayBackend(scenario=SCENE, render=render, side_cameras=side_cameras)
    seen = Frames()
    try:
        for episode in range(2):        # the second episode re-seeds colours and sends its road again
            run_episode(backend, ExpertDriver(seed=1), [seen], seed=40 + episode, episode=episode, duration=seconds,
                        on_failure="stop")
    finally:
        backend.close()
    return np.stack(seen.frames), seen.sides


def assert_same_frames(a, b):
    # two runs in one process differ in a handful of values by 1 (OpenCV's anti-aliasing); allow that, no more
    assert a.shape == b.shape
    differ = a.astype(int) != b.astype(int)
    assert np.abs(a.astype(int) - b.astype(int)).max() <= 1 and differ.sum() <= 10


def test_frames_drawn_in_a_render_process_are_the_frames_drawn_in_place():
    inline, _ = drive(True)
    pending, _ = drive("process")
    assert inline.shape == (180, 88, 200, 3) and inline.std() > 10
    assert_same_frames(inline, pending)


def test_side_camera_frames_too_and_a_pending_frame_acts_as_an_array():
    _, inline = drive(True, (-1.0, 1.0), seconds=2.0)
    _, pending = drive("process", (-1.0, 1.0), seconds=2.0)
    assert len(inline) == len(pending) == 60 and len(inline[0]) == 2
    assert_same_frames(np.stack([np.stack(s) for s in inline]), np.stack([np.stack(s) for s in pending]))
    backend = HighwayBackend(scenario=SCENE, render="process")
    try:
        frame = backend.reset(seed=3).frame
        assert isinstance(frame, PendingFrame) and frame.shape == (88, 200, 3)
        assert np.stack([frame, frame]).shape == (2, 88, 200, 3) and np.asarray(frame, float).dtype == float
        with pytest.raises(ValueError, match="class maps"):
            backend.task.view.render(labels=True)
    finally:
        backend.close()


def test_a_render_process_that_dies_is_reported_not_waited_for():
    backend = HighwayBackend(scenario=SCENE, render="process")
    try:
        backend.reset(seed=3)
        backend.task.view.process.process.kill()
        backend.task.view.process.process.wait()
        with pytest.raises(RenderProcessError, match="render process (stopped|: cannot reach it)"):
            for _ in range(20):
                np.asarray(backend.step(Controls(0.0, 20.0)).frame)
    finally:
        backend.close()


def test_collect_with_a_render_process_records_the_same_dataset(tmp_path):
    kw = dict(frames=120, preset="quick", episode_seconds=4, progress=False)
    collect(tmp_path / "a", render_process=False, **kw)
    collect(tmp_path / "b", render_process=True, **kw)
    a, b = open_dataset(tmp_path / "a"), open_dataset(tmp_path / "b")
    assert len(a) == len(b) == 120
    assert np.array_equal(a.controls, b.controls)
    assert_same_frames(np.stack([a.frame(i) for i in range(120)]), np.stack([b.frame(i) for i in range(120)]))


def test_a_script_without_a_main_guard_can_collect_with_a_render_process(tmp_path):
    script = tmp_path / "record.py"
    script.write_text(textwrap.dedent(f"""
        from e2e_course.record.collect import collect
        r = collect({str(tmp_path / 'ds')!r}, frames=30, preset="quick", progress=False, render_process=True)
        print("RECORDED", r.frames)"""))
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert run.returncode == 0, run.stderr
    assert run.stdout.count("RECORDED 30") == 1


def test_a_render_process_leaves_quietly_when_its_simulator_exits_without_closing(tmp_path):
    script = tmp_path / "forget.py"
    script.write_text("import numpy as np\nfrom e2e_course.drive.backends.highway import HighwayBackend\n"
                      "b = HighwayBackend(render='process')\nnp.asarray(b.reset(seed=0).frame)\n"
                      "print('CHILD', b.task.view.process.process.pid)\n")
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and run.stderr == ""
    wait_until_gone(int(run.stdout.split("CHILD")[1]), "render process (its simulator exited)")   # it sees the socket close


def test_two_simulators_share_one_render_process_and_each_gets_its_own_frames():
    scenes = [{"vehicles_count": 15}, {**SCENE, "curve_radius_scale": 0.5}]
    inline = [HighwayBackend(scenario=s) for s in scenes]
    shared = [HighwayBackend(scenario=s, render="process") for s in scenes]
    try:
        assert shared[0].task.view.process is shared[1].task.view.process
        got = {k: [[], []] for k in ("inline", "shared")}
        for name, pair in (("inline", inline), ("shared", shared)):
            for k, b in enumerate(pair):
                got[name][k].append(np.asarray(b.reset(seed=5 + k).frame))
            for _ in range(30):                 # the two simulators step in turn
                for k, b in enumerate(pair):
                    got[name][k].append(np.asarray(b.step(Controls(0.0, 20.0)).frame))
        for k in range(2):
            assert_same_frames(np.stack(got["inline"][k]), np.stack(got["shared"][k]))
        assert not np.array_equal(got["shared"][0][-1], got["shared"][1][-1])
    finally:
        process = shared[0].task.view.process
        for b in inline + shared:
            b.close()
    assert process.process.poll() is not None          # it ended with its last simulator


def test_outside_posix_the_render_process_is_refused_with_the_reason(monkeypatch):
    from e2e_course.sim import render_process
    monkeypatch.setattr(render_process.os, "name", "nt")
    with pytest.raises(RenderProcessError, match="needs Linux or macOS"):
        render_process.RenderProcess()
