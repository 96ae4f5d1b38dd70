"""Several simulator processes recording one dataset, and how a recording stops
(``e2e-course collect --workers N``; notebook 07, the appendix).

Each worker runs :func:`~e2e_course.record.expert.record_share` on its own episodes (worker ``k`` of
``N``: episodes and seeds ``k, k + N, ...`` after those already recorded) and commits its shards to
the one manifest. The process tree cannot outlive its parent: the kernel sends each worker SIGTERM
when the parent dies (Linux ``PR_SET_PDEATHSIG``; elsewhere a worker notices that its parent
changed). SIGINT and SIGTERM (:class:`StopSignals`) stop every process after its current frame,
with its buffer written; a worker that dies is named in one line and the others stop the same way.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import threading
import traceback
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path

from ..data.dataset import DatasetError
from ..errors import CourseError
from .config import CollectConfig
from .expert import ProgressBar, Share, record_share
from .folder import wait_for_old_workers, worker_lock

PR_SET_PDEATHSIG = 1


class RecordingInterrupted(KeyboardInterrupt):
    """A recording stopped by SIGINT or SIGTERM after writing what it had (``signum`` says which)."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by {signal.Signals(signum).name}; what was written so far is kept")
        self.signum = signum


class StopSignals:
    """While active (main thread only), SIGINT and SIGTERM set :attr:`signum` instead of raising,
    so the recording stops after its current frame with its buffer written; ``stop()`` is true then."""

    def __init__(self):
        self.signum: int | None = None
        self._old: dict = {}

    def __enter__(self) -> StopSignals:  # noqa: PYI034
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._note)
        return self

    def _note(self, signum, frame) -> None:
        if self.signum is None:
            self.signum = signum

    def __exit__(self, *exc) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)
        self._old = {}

    def __call__(self) -> bool:
        return self.signum is not None


def record_here(root: Path, config: CollectConfig, share: Share, have: int) -> None:
    """One process records ``share``; SIGINT/SIGTERM stop it after the current frame."""
    bar = ProgressBar(have + share.frames, have, disable=not config.progress)
    try:
        with StopSignals() as stop:
            record_share(root, config, share, stop, bar)
    finally:
        bar.close()
    if stop.signum is not None:
        raise RecordingInterrupted(stop.signum)


@dataclass
class Worker:
    k: int
    share: Share
    process: multiprocessing.process.BaseProcess
    inbox: multiprocessing.connection.Connection
    outcome: str | None = None         # None while it runs; "" when it finished or stopped when asked

    def describe(self) -> str:
        s = self.share
        return f"worker {self.k} (episodes {s.first_episode}, {s.first_episode + s.stride}, ...)"


def record_in_workers(root: Path, config: CollectConfig, shares: list[Share], have: int) -> None:
    """``len(shares)`` worker processes record their shares into ``root`` (whose writer lock the
    caller holds); returns when all are done, else raises after every worker has stopped."""
    ctx = multiprocessing.get_context("spawn")
    counts = ctx.RawArray("q", len(shares))          # frames each worker holds, for the progress bar
    total = have + sum(s.frames for s in shares)
    bar = ProgressBar(total, have, desc=f"collect ({len(shares)} workers)", disable=not config.progress)
    try:
        with StopSignals() as stop:
            workers = [start_worker(ctx, root, config, share, k, counts) for k, share in enumerate(shares)]
            failure = watch(workers, stop, lambda: bar(sum(counts)))
        wait_for_old_workers(root)          # every worker has ended: their lock files go
    finally:
        bar.close()
    if stop.signum is not None:
        raise RecordingInterrupted(stop.signum)
    if failure:
        raise DatasetError(f"{root}: {failure}; the other workers stopped after writing what they had recorded; "
                           "run the same collect again to resume")


def start_worker(ctx, root: Path, config: CollectConfig, share: Share, k: int, counts) -> Worker:
    """Start worker ``k``. SIGINT is ignored while it starts (an ignored signal stays ignored across
    exec), so a Ctrl-C during its imports reaches it only through its parent."""
    inbox, outbox = ctx.Pipe(duplex=False)
    process = ctx.Process(target=worker_main, args=(str(root), config, share, k, os.getpid(), outbox, counts),
                          name=f"collect-worker-{k}", daemon=False)
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN) if threading.current_thread() is threading.main_thread() \
        else None
    try:
        process.start()
    finally:
        if handler is not None:
            signal.signal(signal.SIGINT, handler)
    outbox.close()
    return Worker(k, share, process, inbox)


def watch(workers: list[Worker], stop: StopSignals, show) -> str | None:
    """Wait for every worker, feeding ``show()``; on a stop signal or a worker's death, ask the rest
    to stop (SIGTERM: after their current frame). Returns the first failure's line, if any."""
    failure, asked = None, False
    while any(w.outcome is None for w in workers):
        wait([w.process.sentinel for w in workers if w.outcome is None], timeout=0.5)
        show()
        for w in workers:
            if w.outcome is None and not w.process.is_alive():
                w.process.join()
                w.outcome = outcome(w, asked or stop())
                failure = failure or (w.outcome and f"{w.describe()} {w.outcome}")
        if (stop() or failure) and not asked:
            for w in workers:
                if w.outcome is None:
                    w.process.terminate()
            asked = True
    show()
    return failure


def outcome(w: Worker, asked: bool) -> str:
    """"" for a worker that finished (or stopped when ``asked``), else what happened to it, in words."""
    try:
        message = w.inbox.recv() if w.inbox.poll() else None
    except EOFError:                     # it said nothing before it ended
        message = None
    w.inbox.close()
    code = w.process.exitcode
    if code == 0 or (asked and code in (128 + signal.SIGINT, 128 + signal.SIGTERM, -signal.SIGTERM)):
        return ""
    if code > 128 and not message:
        return f"was stopped by {signal.Signals(code - 128).name}"
    if message:
        return f"failed: {message}"
    if code < 0:
        return f"was killed by {signal.Signals(-code).name}"
    return f"exited with code {code}"


def die_with_parent() -> None:
    """Linux: the kernel sends this process SIGTERM when its parent dies."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except (OSError, AttributeError):
            pass


def worker_main(root: str, config: CollectConfig, share: Share, k: int, parent: int, outbox, counts) -> None:
    """A worker process: its share recorded, stopped by SIGINT/SIGTERM or its parent's death after
    the current frame; a failure goes to the parent as one line and exit code 1."""
    die_with_parent()
    with StopSignals() as stop:
        orphaned = lambda: os.getppid() != parent
        lock = worker_lock(Path(root), k)
        try:
            record_share(Path(root), config, share, lambda: stop() or orphaned(),
                         lambda n: counts.__setitem__(k, n))
        except CourseError as exc:
            outbox.send(str(exc))
            sys.exit(1)
        except Exception as exc:  # noqa: BLE001  (a bug: its place, on one line, for the report)
            where = traceback.extract_tb(exc.__traceback__)[-1]
            outbox.send(f"{type(exc).__name__}: {exc} (at {Path(where.filename).name}:{where.lineno})")
            sys.exit(1)
        finally:
            lock.release()
    if stop.signum is not None and counts[k] < share.frames:
        sys.exit(128 + stop.signum)           # stopped early: the parent knows whether it asked
