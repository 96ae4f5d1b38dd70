"""Nothing lost, nothing left running: collect under signals, dying workers, interrupted merges,
full and read-only disks, edited manifests and leftovers of a crash (issue 29's cases)."""
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fakes import wait_until_gone

from e2e_course.data.dataset import DatasetError, open_dataset
from e2e_course.record import recorder as recorder_module
from e2e_course.record.collect import collect
from e2e_course.record.config import CollectConfig
from e2e_course.record.workers import RecordingInterrupted

ROOT = Path(__file__).resolve().parents[1]
LONG = ["--preset", "quick", "--frames", "3000"]          # far more than a test waits for


def quick(**kw):
    return CollectConfig.from_preset("quick", progress=False, **{"workers": 1, **kw})


def start_collect(out, *args):
    """``e2e-course collect`` in its own session (so the test can signal its whole group)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "e2e_course", "collect", "--out", str(out), "--no-progress",
                             *LONG, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def committed(out) -> int:
    try:
        return json.loads((Path(out) / "manifest.json").read_text())["counts"]["frames"]
    except (OSError, ValueError, KeyError):
        return 0


def wait_for_frames(out, n: int, proc, timeout: float = 120) -> int:
    end = time.time() + timeout
    while time.time() < end:
        if committed(out) >= n:
            return committed(out)
        if proc.poll() is not None:
            raise AssertionError(f"collect ended early: {proc.communicate()}")
        time.sleep(0.1)
    raise AssertionError(f"{out}: fewer than {n} frames after {timeout} s")


def workers_of(pid: int) -> list[int]:
    """The collect worker processes under ``pid`` (multiprocessing's resource tracker left out)."""
    kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [int(k) for k in kids if b"resource_tracker" not in Path(f"/proc/{k}/cmdline").read_bytes()]


def assert_one_line(err: str, wanted: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines and wanted in lines[-1], err
    for bad in ("Traceback", "BrokenProcessPool", "leaked", "StopIteration"):
        assert bad not in err, err


def assert_intact(out) -> int:
    """The dataset opens, its files are exactly those the manifest lists, and no frame is there twice."""
    ds = open_dataset(out)
    listed = {f"{s['name']}.{k}.npy" for s in ds.manifest["shards"] for k in ("frames", "controls", "meta")}
    assert {p.name for p in (Path(out) / "shards").iterdir()} == listed
    rows = {(int(m["episode"]), int(m["step"]), int(m["strategy"])) for m in ds.meta}
    assert len(rows) == len(ds)
    assert not list(Path(out).rglob("*.tmp"))
    return len(ds)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_stops_every_process_after_its_frame_keeps_everything_and_exits_130(tmp_path, workers):
    out = tmp_path / "ds"
    proc = start_collect(out, "--workers", workers)
    wait_for_frames(out, 30, proc)
    children = workers_of(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)                     # what Ctrl-C in a terminal does
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert_one_line(err, "interrupted; what was written so far is kept")
    for pid in children:
        wait_until_gone(pid, "worker")
    kept = assert_intact(out)
    assert kept >= 30
    again = collect(out, quick(frames=kept + 20))          # no stale lock; resumes
    assert again.new_frames == 20


def test_sigterm_to_the_parent_alone_stops_its_workers_and_exits_143(tmp_path):
    out = tmp_path / "ds"
    proc = start_collect(out, "--workers", "2")
    wait_for_frames(out, 30, proc)
    children = workers_of(proc.pid)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143
    assert_one_line(err, "interrupted; what was written so far is kept")
    for pid in children:
        wait_until_gone(pid, "worker")
    assert assert_intact(out) >= 30


def test_workers_die_with_their_parent_and_write_their_buffers(tmp_path):
    out = tmp_path / "ds"
    proc = start_collect(out, "--workers", "2")
    wait_for_frames(out, 30, proc)
    children = workers_of(proc.pid)
    assert len(children) == 2
    proc.kill()                                            # kill -9: no chance to tell anyone
    proc.communicate(timeout=30)                           # stdout/stderr close: nothing holds them
    for pid in children:
        wait_until_gone(pid, "orphaned worker", tries=300)
    kept = assert_intact(out)
    again = collect(out, quick(frames=kept + 15))          # their locks went with them
    assert again.new_frames == 15


def test_a_worker_that_dies_is_named_in_one_line_and_the_others_write_what_they_have(tmp_path):
    out = tmp_path / "ds"
    proc = start_collect(out, "--workers", "2")
    wait_for_frames(out, 30, proc)
    victim, other = workers_of(proc.pid)
    os.kill(victim, signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert_one_line(err, "was killed by SIGKILL; the other workers stopped after writing what they had recorded")
    assert "error:" in err and "worker " in err
    wait_until_gone(other, "the other worker")
    kept = len(open_dataset(out))      # the killed worker may have left a chunk it never listed: the next writer's
    assert collect(out, quick(frames=kept + 15)).frames == kept + 15      # open tidies it
    assert assert_intact(out) == kept + 15


def test_ctrl_c_during_a_shard_merge_neither_duplicates_chunks_nor_leaves_a_lock(tmp_path, monkeypatch):
    merge = recorder_module.write_shard

    def interrupted_merge(*args):
        os.kill(os.getpid(), signal.SIGINT)                # arrives in the middle of the merge
        return merge(*args)

    monkeypatch.setattr(recorder_module, "write_shard", interrupted_merge)
    out = tmp_path / "ds"
    with pytest.raises(RecordingInterrupted):
        collect(out, quick(frames=300, episode_seconds=2))
    kept = assert_intact(out)
    assert kept == 30                                      # the first episode, merged once, then stopped
    monkeypatch.setattr(recorder_module, "write_shard", merge)
    assert collect(out, quick(frames=60, episode_seconds=2)).new_frames == 30
    assert assert_intact(out) == 60


def test_a_folder_holding_only_partial_files_of_a_crash_resumes(tmp_path):
    out = tmp_path / "ds"
    (out / "shards").mkdir(parents=True)
    (out / "shards" / "chunk-18f0-1a.frames.npy").write_bytes(b"half a chunk")
    (out / "shards" / ".chunk-18f0-1a.meta.npy.x1.tmp").write_bytes(b"")
    (out / ".manifest.json.k2.tmp").write_bytes(b"{")
    (out / ".writer.lock").write_bytes(b"")
    assert collect(out, quick(frames=20)).frames == 20
    assert assert_intact(out) == 20
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("my notes")
    with pytest.raises(DatasetError, match="holds no dataset .*notes.txt"):
        collect(tmp_path / "mine", quick(frames=20))


def test_temp_files_a_kill_at_the_rename_left_are_removed_on_open(tmp_path):
    out = tmp_path / "ds"
    collect(out, quick(frames=20))
    (out / ".manifest.json.a1b2.tmp").write_text("{}")
    (out / "shards" / ".shard-00000-1.frames.npy.c3.tmp").write_bytes(b"\0" * 100)
    assert collect(out, quick(frames=35)).new_frames == 15
    assert not list(out.rglob("*.tmp"))


def test_the_writer_lock_is_the_kernels_a_live_holder_is_named_and_a_dead_ones_is_free(tmp_path):
    out = tmp_path / "ds"
    out.mkdir()
    script = (f"import time\nfrom e2e_course.record.folder import WriterLock\nWriterLock({str(out)!r})\n"
              "print('held', flush=True)\ntime.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", script], env={**os.environ, "PYTHONPATH": str(ROOT)},
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(DatasetError, match=f"being written by another recording \\(process {holder.pid}: .*python"):
        collect(out, quick(frames=10))
    holder.kill()
    holder.wait()
    (out / ".writer.pid").write_text("1")                  # its id now names another live process: no matter
    assert collect(out, quick(frames=10)).frames == 10


def test_edited_manifest_totals_are_a_one_line_error_naming_the_field(tmp_path):
    out = tmp_path / "ds"
    collect(out, quick(frames=30))
    path = out / "manifest.json"
    good = json.loads(path.read_text())
    for field, edit in (("counts.frames", lambda m: m["counts"].update(frames=100000)),
                        ("counts.per_strategy.lane_center", lambda m: m["counts"]["per_strategy"].update(lane_center=1)),
                        ("episodes[episode=0].frames", lambda m: m["episodes"][0].update(frames=3))):
        bad = json.loads(json.dumps(good))
        edit(bad)
        path.write_text(json.dumps(bad))
        with pytest.raises(DatasetError, match=re.escape(field) + " is .* but the shards hold"):
            open_dataset(out)
        with pytest.raises(DatasetError, match=re.escape(field)):
            collect(out, quick(frames=60))
    path.write_text(json.dumps(good))
    assert len(open_dataset(out)) == 30


def test_dataset_info_into_a_pipe_closed_early_ends_quietly(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "e2e_course", "dataset-info", str(ROOT / "datasets" / "sample")],
                            env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()                                    # `| head` that has read what it wanted
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0 and "Error" not in err and "Traceback" not in err, err


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MB tmpfs (about 37 dashcam frames), mounted where the test runs as root."""
    if os.geteuid() != 0:
        pytest.skip("a full disk is simulated with a small tmpfs, which needs root to mount")
    disk = tmp_path / "disk"
    disk.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(disk)], capture_output=True, check=False)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_full_disk_is_one_line_naming_the_folder_and_bytes_and_keeps_what_was_written(small_disk, capsys):
    from e2e_course.cli import main
    out = small_disk / "ds"
    assert main(["collect", "--out", str(out), "--preset", "quick", "--frames", "200", "--workers", "1",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{out}: disk full" in err[0] and "more needed" in err[0], err
    kept = assert_intact(out)
    assert 0 < kept < 200 and f"the {kept:,} frames written so far are kept" in err[0]
    assert main(["collect", "--out", str(out), "--preset", "quick", "--frames", "200", "--workers", "1",
                 "--no-progress"]) == 2                   # still full: the resume says so in one line too
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{out}: disk full" in err[0], err
    assert len(open_dataset(out)) == kept


def test_a_read_only_folder_is_one_line_naming_the_folder_and_bytes(small_disk, capsys):
    from e2e_course.cli import main
    out = small_disk / "ds"
    collect(out, quick(frames=15))
    subprocess.run(["mount", "-o", "remount,ro", str(small_disk)], check=True)
    assert main(["collect", "--out", str(out), "--preset", "quick", "--frames", "30", "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{out}: output folder cannot be written" in err[0] and "bytes" in err[0], err
    assert len(open_dataset(out)) == 15
    np.testing.assert_array_equal(open_dataset(out).controls.shape, (15, 2))
