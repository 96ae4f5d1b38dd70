"""Recording in the render process: the same dataset, resumed, its errors raised, nothing lost when the simulator dies."""
import json
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from e2e_course.drive.backends.highway import HighwayBackend
from e2e_course.record.collect import collect
from e2e_course.data.dataset import DatasetError, open_dataset
from e2e_course.drive.drivers.expert import ExpertDriver
from e2e_course.drive.loop import run_episode
from e2e_course.record.recorder import DatasetRecorder
from e2e_course.record.recorder_process import ProcessRecorder
from e2e_course.sim.render_process import RenderProcessError
from fakes import wait_until_gone

QUICK = dict(preset="quick", episode_seconds=4, progress=False)


def test_collect_resumes_a_dataset_recorded_in_place_and_the_manifest_comes_back(tmp_path):
    out = tmp_path / "ds"
    first = collect(out, frames=60, render_process=False, **QUICK)
    second = collect(out, frames=150, render_process=True, **QUICK)
    assert (first.frames, second.frames, second.new_frames) == (60, 150, 90)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["counts"]["frames"] == len(open_dataset(out)) == 150
    assert [e["episode"] for e in manifest["episodes"]] == [0, 1, 2]      # 60 frames per 4-s episode
    assert all(s["name"].startswith("shard-") for s in manifest["shards"])   # compacted at the end
    assert not (out / ".writer.lock").exists()


def test_a_top_down_view_sends_its_frames_and_records_the_same_dataset(tmp_path):
    kw = dict(frames=45, view="heading", **QUICK)
    a = open_dataset(collect(tmp_path / "a", render_process=False, **kw).out)
    b = open_dataset(collect(tmp_path / "b", render_process=True, **kw).out)
    assert np.array_equal(a.controls, b.controls)
    assert np.array_equal(np.stack([a.frame(i) for i in range(45)]), np.stack([b.frame(i) for i in range(45)]))


def test_a_folder_it_must_refuse_is_refused_with_the_recorders_own_error(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(DatasetError, match="folder is not empty and holds no dataset"):
        ProcessRecorder(tmp_path, (88, 200, 3), "highway", 15.0)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_the_folder_is_locked_while_the_render_process_writes_it(tmp_path):
    rec = ProcessRecorder(tmp_path / "ds", (88, 200, 3), "highway", 15.0)
    try:
        with pytest.raises(DatasetError, match="being written by another recording"):
            DatasetRecorder(tmp_path / "ds", (88, 200, 3), "highway", 15.0)
    finally:
        rec.close()
    DatasetRecorder(tmp_path / "ds", (88, 200, 3), "highway", 15.0).close()      # free again


def test_a_write_that_fails_in_the_render_process_is_raised_in_the_simulators(tmp_path):
    backend = HighwayBackend(render="process")
    rec = ProcessRecorder(tmp_path / "ds", backend.frame_shape, backend.name, backend.fps)
    try:
        shutil.rmtree(tmp_path / "ds")             # the next chunk has nowhere to go
        with pytest.raises(RenderProcessError, match="No such file or directory"):
            run_episode(backend, ExpertDriver(seed=0), [rec], seed=0, max_steps=150, on_failure="ignore")
        rec.close()                                # nothing more to write: it does not wait or raise again
    finally:
        backend.close()
    again = HighwayBackend(render="process")       # the next user gets a render process that works
    try:
        assert again.task.view.process is not backend.task.view.process
        assert np.asarray(again.reset(seed=0).frame).std() > 10
    finally:
        again.close()


def test_what_was_sent_is_written_when_the_simulators_process_dies(tmp_path):
    script = tmp_path / "die.py"
    script.write_text(textwrap.dedent(f"""
        import os
        from e2e_course.drive.backends.highway import HighwayBackend
        from e2e_course.drive.drivers.expert import ExpertDriver
        from e2e_course.drive.loop import run_episode
        from e2e_course.record.recorder_process import ProcessRecorder
        b = HighwayBackend(render="process")
        rec = ProcessRecorder({str(tmp_path / 'ds')!r}, b.frame_shape, b.name, b.fps)
        run_episode(b, ExpertDriver(seed=0), [rec], seed=0, max_steps=100, on_failure="ignore")
        print("CHILD", b.task.view.process.process.pid, flush=True)
        os._exit(3)                                # no close, no clean-up: a crash
        """))
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 3, run.stderr
    wait_until_gone(int(run.stdout.split("CHILD")[1]), "render process (its simulator died)")
    ds = open_dataset(tmp_path / "ds")
    assert len(ds) == 100 and ds.meta["step"].tolist() == list(range(100))
    assert not (tmp_path / "ds" / ".writer.lock").exists()


def test_a_relative_folder_is_the_simulators_current_folder(tmp_path, monkeypatch):
    backend = HighwayBackend(render="process")     # started in another folder
    try:
        np.asarray(backend.reset(seed=0).frame)
        monkeypatch.chdir(tmp_path)
        rec = ProcessRecorder("ds", backend.frame_shape, backend.name, backend.fps)
        run_episode(backend, ExpertDriver(seed=0), [rec], seed=0, max_steps=20, on_failure="ignore")
        rec.close()
    finally:
        backend.close()
    assert len(open_dataset(tmp_path / "ds")) == 20


def test_the_render_process_leaves_ctrl_c_to_the_simulators_process():
    backend = HighwayBackend(render="process")
    try:
        np.asarray(backend.reset(seed=0).frame)     # it answers: it is serving
        pid = backend.task.view.process.process.pid
        ignored = next(line for line in open(f"/proc/{pid}/status") if line.startswith("SigIgn:"))
        assert int(ignored.split()[1], 16) & (1 << (2 - 1))         # SIGINT is signal 2
    finally:
        backend.close()


def test_collect_records_in_the_render_process_unless_told_not_to(tmp_path, monkeypatch):
    from e2e_course.record import collect as collect_module
    from e2e_course.cli import main
    made = []
    monkeypatch.setattr(collect_module, "ProcessRecorder",
                        lambda *a, **k: made.append("process") or ProcessRecorder(*a, **k))
    monkeypatch.setattr(collect_module, "DatasetRecorder",
                        lambda *a, **k: made.append("in place") or DatasetRecorder(*a, **k))
    args = ["collect", "--frames", "15", "--preset", "quick", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b"), "--no-render-process"]) == 0
    assert made == ["process", "in place"]
    assert len(open_dataset(tmp_path / "a")) == len(open_dataset(tmp_path / "b")) == 15
