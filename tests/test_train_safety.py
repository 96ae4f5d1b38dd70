"""Nothing a run trained is lost or silently wrong (issue 29): the same data twice is refused, a
resume keeps the run's settings, a damaged last.pt is named with the way back through best.pt,
and a kill at the checkpoint's rename leaves no temp file behind the next run."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fakes import LearnableBackend, record_labelled

from e2e_course.learn.checkpoint import CheckpointError, CorruptCheckpoint, load_checkpoint
from e2e_course.learn.train import TrainError, train

FAST = dict(batch_size=16, patience=10, progress=False, log=None)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return record_labelled(tmp_path_factory.mktemp("safety") / "data", LearnableBackend, 4, 15)


@pytest.fixture(scope="module")
def run(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "run"
    train(data, "pilotnet", out, preset="quick", epochs=2, **FAST)
    return out


def test_the_same_folder_twice_is_refused_naming_both(data, tmp_path):
    with pytest.raises(TrainError, match=rf"--data {data} is the same folder as --data {data}"):
        train([data, data], "pilotnet", tmp_path / "twice", preset="quick", epochs=1, **FAST)
    link = tmp_path / "link"
    link.symlink_to(data)
    with pytest.raises(TrainError, match="is the same folder as"):
        train([data, link], "pilotnet", tmp_path / "linked", preset="quick", epochs=1, **FAST)
    copy = tmp_path / "copy"
    shutil.copytree(data, copy)
    with pytest.raises(TrainError, match=rf"--data {copy} holds the same recording \(shards\) as --data {data}"):
        train([data, copy], "pilotnet", tmp_path / "copied", preset="quick", epochs=1, **FAST)
    assert not (tmp_path / "twice").exists() and not (tmp_path / "copied").exists()


def test_resume_refuses_another_preset_or_batch_size_naming_the_field(run, data):
    before = (run / "last.pt").read_bytes()
    with pytest.raises(CheckpointError, match=r"started with preset='quick', this one has preset='laptop'"):
        train(data, "pilotnet", run, preset="laptop", epochs=3, resume=True, **FAST)
    with pytest.raises(CheckpointError, match=r"batch_size=16, this one has batch_size=32"):
        train(data, "pilotnet", run, preset="quick", epochs=3, resume=True, **{**FAST, "batch_size": 32})
    with pytest.raises(CheckpointError, match=r"val_frames"):
        train(data, "pilotnet", run, preset="quick", epochs=3, resume=True, val_frames=7, **FAST)
    assert (run / "last.pt").read_bytes() == before           # nothing written by a refused resume


def damage(path: Path, byte: int, offset_fraction: float = 0.5, size: int = 4096) -> None:
    data = bytearray(path.read_bytes())
    at = int(len(data) * offset_fraction)
    data[at:at + size] = bytes([byte]) * min(size, len(data) - at)
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("byte", [0x00, 0xFF], ids=["zeros", "0xff"])
def test_a_damaged_last_pt_is_named_with_the_way_back_through_best_pt(run, data, tmp_path, byte):
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    damage(copy / "last.pt", byte)
    with pytest.raises(CorruptCheckpoint) as info:
        train(data, "pilotnet", copy, preset="quick", epochs=3, resume=True, **FAST)
    message = str(info.value)
    assert "\n" not in message and str(copy / "last.pt") in message and "best.pt" in message, message
    # the way back the message gives: best.pt over last.pt, then --resume
    shutil.copy(copy / "best.pt", copy / "last.pt")
    r = train(data, "pilotnet", copy, preset="quick", epochs=3, resume=True, **FAST)
    best = load_checkpoint(run / "best.pt")
    kept = best["train_state"]["history"]                      # the epochs up to the best one
    assert [h["epoch"] for h in r.history] == [1, 2, 3] and r.history[:len(kept)] == kept


KILL_AT_RENAME = """
import os, signal, sys
import e2e_course.files as files
real = os.replace
def replace(src, dst):
    if str(dst).endswith("last.pt"):
        os.kill(os.getpid(), signal.SIGKILL)
    return real(src, dst)
files.os.replace = replace
from e2e_course.learn.train import train
train(sys.argv[1], "pilotnet", sys.argv[2], preset="quick", epochs=1, batch_size=16, progress=False, log=None)
"""


def test_a_kill_at_the_rename_leaves_a_temp_file_the_next_run_removes(data, tmp_path):
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run([sys.executable, "-c", KILL_AT_RENAME, str(data), str(out)], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == -9, done.stderr[-2000:]
    left = list(out.glob(".last.pt.*.tmp"))
    assert len(left) == 1 and not (out / "last.pt").exists()
    r = train(data, "pilotnet", out, preset="quick", epochs=1, resume=True, **FAST)
    assert r.stopped == "completed" and (out / "last.pt").is_file()
    assert list(out.glob(".*.tmp")) == []
