"""The dataset folder while it is written: who may write it, and what a crash left (notebook 07, the appendix).

* :class:`WriterLock` is an OS file lock (``filelock``) on ``.writer.lock``, held by the one
  recording that owns the folder (``collect``'s main process, or a lone recorder); the kernel
  drops it when that process dies, so no stale lock ever needs taking over;
* each ``collect`` worker holds its own ``.worker-<k>.lock`` while it writes, so a new recording
  waits for an old run's workers that are still writing their last frames;
* :func:`manifest_lock` serialises the short read-change-write of ``manifest.json`` between
  workers (the manifest is the commit point; a worker's shards count once it lists them);
* :func:`prepare_folder` refuses a foreign folder but accepts one that holds only this course's
  partial files (a crash before the first manifest), and :func:`tidy` removes what a crash left:
  temp files, shard files the manifest does not list.
"""
from __future__ import annotations

import errno
import os
import re
import shutil
from pathlib import Path
from typing import ClassVar

from filelock import FileLock, Timeout

from ..data.dataset import MANIFEST, SHARD_DIR, DatasetError, frame_encoding, shard_paths
from ..files import atomic_write_text

LOCK, PID_FILE, MANIFEST_LOCK = ".writer.lock", ".writer.pid", ".manifest.lock"
WORKER_LOCK = re.compile(r"\.worker-\d+\.lock")
TEMP_FILE = re.compile(r"\..+\.tmp")
SHARD_FILE = re.compile(r"(chunk|shard)-[0-9a-f-]+\.(frames|controls|meta|offsets)\.npy")
COURSE_FILES = re.compile(rf"{re.escape(LOCK)}|{re.escape(PID_FILE)}|{re.escape(MANIFEST_LOCK)}|"
                          rf"{WORKER_LOCK.pattern}|{TEMP_FILE.pattern}")
WRITE_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM}


class WriterLock:
    """``root`` written by this process alone: taken before anything is written, released by
    :meth:`release` or by the process's death. A second writer is refused naming the first; a
    lock this process still holds (a notebook cell that stopped without closing its recorder)
    is taken over, as a dead process's would be."""

    held: ClassVar[dict] = {}          # folder -> the WriterLock this process holds on it

    def __init__(self, root: Path):
        self.root = Path(root)
        key = self.root.resolve()
        if key in WriterLock.held:
            WriterLock.held.pop(key).release()
        self.lock = FileLock(self.root / LOCK, timeout=0)
        try:
            self.lock.acquire()
        except Timeout:
            raise DatasetError(f"{self.root}: being written by another recording ({_owner(self.root)}); wait for "
                               "it to finish or choose another --out") from None
        try:
            wait_for_old_workers(self.root)
            atomic_write_text(self.root / PID_FILE, str(os.getpid()))
        except BaseException:
            self.lock.release()
            raise
        WriterLock.held[key] = self

    def release(self) -> None:
        if self.lock.is_locked:
            (self.root / PID_FILE).unlink(missing_ok=True)
            self.lock.release()
        if WriterLock.held.get(self.root.resolve()) is self:
            del WriterLock.held[self.root.resolve()]


def remove_lock_files(root: Path) -> None:
    """The lock files of a folder that is being removed because nothing was recorded into it."""
    for path in (root / LOCK, root / MANIFEST_LOCK):
        path.unlink(missing_ok=True)


def _owner(root: Path) -> str:
    """Who holds ``root``'s writer lock, as the refusal names it: the process id and its command."""
    try:
        pid = int((root / PID_FILE).read_text().strip())
    except (OSError, ValueError):
        return "a process that has not written its id yet"
    try:
        command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
    except OSError:
        command = ""
    return f"process {pid}" + (f": {command[:80]}" if command else "")


def wait_for_old_workers(root: Path) -> None:
    """Refuse while a worker of an earlier recording still writes (its parent died; it is finishing
    its last frame); drop the lock files of workers that are gone."""
    for path in sorted(root.glob(".worker-*.lock")):
        lock = FileLock(path, timeout=0)
        try:
            lock.acquire()
        except Timeout:
            raise DatasetError(f"{root}: a worker of an earlier recording is still writing its last frames "
                               f"({path.name}); run again in a few seconds") from None
        lock.release()
        path.unlink(missing_ok=True)


def worker_lock(root: Path, k: int) -> FileLock:
    """Worker ``k``'s lock, held while it writes (see :func:`wait_for_old_workers`)."""
    lock = FileLock(Path(root) / f".worker-{k}.lock", timeout=0)
    lock.acquire()
    return lock


def manifest_lock(root: Path) -> FileLock:
    """The lock around one read-change-write of ``root``'s manifest (held for milliseconds)."""
    return FileLock(Path(root) / MANIFEST_LOCK, timeout=60)


def prepare_folder(root: Path, need: int | None = None) -> None:
    """Create ``root/shards`` and check it can be written; refuse a non-empty folder that holds
    neither a dataset nor only this course's partial files. ``need``: the bytes the recording
    will write, named when the folder cannot be written."""
    if root.exists() and not root.is_dir():
        raise DatasetError(f"{root}: exists and is not a folder")
    if root.is_dir() and not (root / MANIFEST).exists():
        foreign = [p for p in root.iterdir() if not _course_file(p)]
        if foreign:
            raise DatasetError(f"{root}: folder is not empty and holds no dataset ({MANIFEST}; it holds "
                               f"{foreign[0].name}); refusing to write into it")
    try:
        (root / SHARD_DIR).mkdir(parents=True, exist_ok=True)
        probe = root / SHARD_DIR / ".write-test.tmp"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        wanted = f"; the recording needs about {need:,} bytes there" if need else ""
        raise DatasetError(f"{root}: output folder cannot be written ({exc.strerror or exc}){wanted}") from None


def _course_file(path: Path) -> bool:
    """A file a recording of this course leaves before its first manifest: locks, temp files, shards."""
    if path.name == SHARD_DIR and path.is_dir():
        return all(SHARD_FILE.fullmatch(p.name) or TEMP_FILE.fullmatch(p.name) for p in path.iterdir())
    return path.is_file() and COURSE_FILES.fullmatch(path.name) is not None


def tidy(root: Path, manifest: dict | None = None) -> None:
    """Delete what a crash left: temp files, and shard files ``manifest`` does not list (all of
    them when there is no manifest yet). Only the holder of the writer lock calls this."""
    encoding = frame_encoding(manifest or {})
    listed = {p.name for s in (manifest or {}).get("shards", []) for p in shard_paths(root, s["name"], encoding).values()}
    for p in root.iterdir():
        if p.is_file() and TEMP_FILE.fullmatch(p.name):
            p.unlink()
    for p in (root / SHARD_DIR).iterdir():
        if p.name not in listed:
            p.unlink()


def write_failure(root: Path, exc: OSError, need: int, kept: int) -> DatasetError:
    """The one line for a write that failed on a full disk or a folder that turned read-only."""
    try:
        free = shutil.disk_usage(root).free
    except OSError:
        free = 0
    what = "disk full" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else f"cannot write ({exc.strerror})"
    return DatasetError(f"{root}: {what}: {free:,} bytes free, about {need:,} more needed for the frames still to "
                        f"record; the {kept:,} frames written so far are kept and readable; make room and run "
                        "again to resume")
