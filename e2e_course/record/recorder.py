"""Record frames and labels to a dataset folder (format: datasets/README.md; notebook 07, the appendix).

:class:`DatasetRecorder` is an observer of the closed loop, built from small pieces:

* :mod:`e2e_course.record.folder` refuses a folder that is not a dataset, takes the writer lock
  and removes what a crash left;
* :func:`new_manifest` / :func:`resume_manifest` start or continue the manifest (the commit point);
* :class:`FrameBuffer` holds the last second of driving in memory;
* :func:`write_chunk` and :func:`write_shard` put it on disk: every ``flush_seconds`` of driving
  the buffer becomes a small chunk shard (temp file, fsync, rename), then the manifest is
  rewritten the same way, so a crash loses at most that interval; at each episode end the
  writer's chunks are merged into one shard, again by rename. Each commit re-reads the manifest
  under a short lock and adds this writer's changes, so several ``collect`` workers write one
  dataset.

Recording again into the same folder resumes the same dataset.
"""
from __future__ import annotations

import itertools
import os
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .._version import __version__
from ..data.dataset import (
    FRAME_ENCODINGS,
    MANIFEST,
    META_DTYPE,
    SCHEMA_VERSION,
    SHARD_DIR,
    FRAME_TAGS,
    DatasetError,
    encode_frames,
    frame_encoding,
    read_manifest,
    shard_paths,
    verify_totals,
)
from ..drive.loop import Observer
from ..files import atomic_save_npy, atomic_write_json, fsync_dir
from .folder import WRITE_ERRORS, WriterLock, manifest_lock, prepare_folder, tidy, write_failure

UNITS = {"steering": "-100 (left) .. 100 (right)", "throttle": "-60 (full brake) .. 60 (full throttle)",
         "speed": "m/s", "lateral_offset": "m, + = right of lane centre", "heading_error": "rad",
         "time": "s (simulated)"}


# -- the manifest ---------------------------------------------------------------------------------
def new_manifest(backend: str, frame_shape, fps: float) -> dict:
    return {"schema_version": SCHEMA_VERSION, "backend": backend, "frame_shape": list(frame_shape),
            "frame_dtype": "uint8", "fps": fps, "units": UNITS, "strategies": list(FRAME_TAGS),
            "package_version": __version__, "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "shards": [], "episodes": [], "counts": {"frames": 0, "per_strategy": {}},
            "seeds": [], "collisions": 0, "unintended_lane_departures": 0, "settings": {}}


def resume_manifest(root: Path, backend: str, frame_shape, view: str | None) -> dict:
    """The manifest of the dataset at ``root``, checked against what this recording makes."""
    manifest = read_manifest(root)
    where = root / MANIFEST
    old_view = manifest.get("settings", {}).get("view")
    if view is not None and old_view is not None and old_view != view:
        raise DatasetError(f"{where}: existing dataset was recorded with view {old_view!r}, this recording "
                           f"uses {view!r}; choose another --out")
    if tuple(manifest["frame_shape"]) != tuple(frame_shape):
        raise DatasetError(f"{where}: existing dataset has frame_shape {manifest['frame_shape']}, this "
                           f"recording makes {list(frame_shape)}; choose another --out")
    if manifest["backend"] != backend:
        raise DatasetError(f"{where}: existing dataset is from backend {manifest['backend']!r}, "
                           f"not {backend!r}; choose another --out")
    return manifest


def write_manifest(root: Path, manifest: dict) -> None:
    manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    manifest["package_version"] = __version__
    atomic_write_json(root / MANIFEST, manifest)


_WRITES = itertools.count()   # in file names: recorders of lanes driven side by side share a process

# -- frames in memory, then on disk -------------------------------------------------------------
class FrameBuffer:
    """Frames, labels and metadata rows of the last flush interval."""

    def __init__(self):
        self.frames, self.controls, self.meta = [], [], []

    def __len__(self) -> int:
        return len(self.frames)

    def add(self, frame, controls: tuple, meta_row: tuple) -> None:
        self.frames.append(frame)
        self.controls.append(controls)
        self.meta.append(meta_row)

    def take(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The buffered rows as (frames, controls, meta) arrays; the buffer is emptied."""
        arrays = (np.stack(self.frames).astype(np.uint8, copy=False), np.asarray(self.controls, np.float32),
                  np.array(self.meta, dtype=META_DTYPE))
        self.frames, self.controls, self.meta = [], [], []
        return arrays


def write_chunk(root: Path, frames: np.ndarray, controls: np.ndarray, meta: np.ndarray,
                encoding: str = "raw") -> dict:
    """The .npy files of one chunk shard, each atomic; returns its manifest entry (with the
    arrays as written under ``"arrays"``, which :func:`write_shard` merges without reading them back).
    The name carries the process id: several workers write chunks into one folder."""
    name = f"chunk-{time.time_ns():x}-{os.getpid():x}-{next(_WRITES):x}"
    paths = shard_paths(root, name, encoding)
    arrays = {"frames": frames, "controls": controls, "meta": meta}
    if encoding == "png":
        arrays["frames"], arrays["offsets"] = encode_frames(frames)
    for key, array in arrays.items():
        atomic_save_npy(paths[key], array, sync_dir=False)
    fsync_dir(root / SHARD_DIR)       # the three renames, before the manifest names them
    return {"name": name, "frames": len(frames), "arrays": arrays}


def write_shard(root: Path, encoding: str, chunks: list[dict], number: int) -> dict:
    """The files of one shard merging ``chunks`` (their arrays, else read from disk); its manifest entry."""
    parts = [shard_paths(root, c["name"], encoding) for c in chunks]
    name = f"shard-{number:05d}-{time.time_ns():x}-{os.getpid():x}-{next(_WRITES):x}"
    out = shard_paths(root, name, encoding)
    for key in out:
        pieces = [c["arrays"][key] if "arrays" in c else np.load(p[key], allow_pickle=False)
                  for c, p in zip(chunks, parts)]
        if key == "offsets":          # each chunk's offsets start at 0: shift them along the merged blob
            starts = np.cumsum([0] + [int(p[-1]) for p in pieces[:-1]])
            pieces = [pieces[0]] + [p[1:] + s for p, s in zip(pieces[1:], starts[1:])]
        atomic_save_npy(out[key], np.concatenate(pieces), sync_dir=False)
    fsync_dir(root / SHARD_DIR)
    return {"name": name, "frames": sum(int(c["frames"]) for c in chunks)}


def replace_shards(manifest: dict, names: set, entry: dict) -> bool:
    """Put ``entry`` where the first of the shards ``names`` was and drop them; False (and nothing
    changed) when the manifest lists none of them."""
    first = next((i for i, s in enumerate(manifest["shards"]) if s["name"] in names), None)
    if first is None:
        return False
    manifest["shards"] = [s for s in manifest["shards"] if s["name"] not in names]
    manifest["shards"].insert(first, entry)
    return True


def delete_shard_files(root: Path, encoding: str, names) -> None:
    for name in names:
        for f in shard_paths(root, name, encoding).values():
            f.unlink(missing_ok=True)


def merge_leftover_chunks(root: Path, manifest: dict) -> None:
    """Merge the chunk shards a stopped or crashed recording left listed into one shard (the
    writer lock's holder does this before anyone records)."""
    chunks = [s for s in manifest["shards"] if s["name"].startswith("chunk-")]
    if not chunks:
        return
    encoding = frame_encoding(manifest)
    entry = write_shard(root, encoding, chunks, shard_number(manifest))
    replace_shards(manifest, {c["name"] for c in chunks}, entry)
    write_manifest(root, manifest)
    delete_shard_files(root, encoding, [c["name"] for c in chunks])


def shard_number(manifest: dict) -> int:
    return len([s for s in manifest["shards"] if s["name"].startswith("shard-")])


def meta_row(episode: int, seed, step: int, status, strategy: str, executed, lateral_offset=None) -> tuple:
    """One frame's metadata row (``META_DTYPE``'s fields, in order)."""
    lat = status.lateral_offset if lateral_offset is None else lateral_offset
    return (episode, -1 if seed is None else seed, step, status.time, FRAME_TAGS.index(strategy), status.speed,
            np.nan if lat is None else lat, np.nan if status.heading_error is None else status.heading_error,
            -1 if status.lane_index is None else status.lane_index, executed.steering, executed.throttle)


def departures(status) -> tuple[int, int]:
    """(collision, unintended lane departure) of a step's outcome, 0 or 1 each."""
    return int(status.collided), int(status.out_of_lane and not status.collided)


def add_counts(counts: dict, meta: np.ndarray) -> None:
    """Add a chunk's frames to ``counts`` (``frames`` and ``per_strategy``)."""
    counts["frames"] += len(meta)
    for k, n in zip(*np.unique(meta["strategy"], return_counts=True)):
        name = FRAME_TAGS[int(k)]
        counts["per_strategy"][name] = counts["per_strategy"].get(name, 0) + int(n)


class Changes:
    """What this writer added since its last commit, applied to the manifest as it is on disk
    (other workers commit between): counts, outcomes, its current episode's record."""

    def __init__(self):
        self.counts, self.collisions, self.departures = {"frames": 0, "per_strategy": {}}, 0, 0

    def __bool__(self) -> bool:
        return bool(self.counts["frames"] or self.collisions or self.departures)

    def apply(self, manifest: dict, episode: dict | None) -> None:
        total = manifest["counts"]
        total["frames"] += self.counts["frames"]
        for k, n in self.counts["per_strategy"].items():
            total["per_strategy"][k] = total["per_strategy"].get(k, 0) + n
        manifest["collisions"] += self.collisions
        manifest["unintended_lane_departures"] += self.departures
        if episode is not None and episode["frames"]:
            at = next((i for i, e in enumerate(manifest["episodes"]) if e["episode"] == episode["episode"]), None)
            if at is None:
                manifest["episodes"].append(dict(episode))
            else:
                manifest["episodes"][at] = dict(episode)
            # workers commit in any order; readers see the episodes (and seeds) in episode order
            manifest["episodes"].sort(key=lambda e: e["episode"])
            manifest["seeds"] = [int(e["seed"]) for e in manifest["episodes"] if e["seed"] is not None]


# -- the observer ---------------------------------------------------------------------------------
SHARD_FRAMES = 2048      # chunks are merged into a shard at each episode end, or once they hold this many


class DatasetRecorder(Observer):
    """Observer that writes every step's frame and label to ``out``.

    ``frame_shape`` and ``backend`` (and ``extra["view"]``) must match an existing dataset at
    ``out`` (then it resumes); ``extra`` lands in the manifest's settings (scenario, view,
    label mode, strategy mix). Other observers add frames with :meth:`record` (side cameras).
    Alone it takes the folder's :class:`~e2e_course.record.folder.WriterLock`; a ``collect``
    worker passes ``shared=True`` (its parent holds the lock and tidied the folder) and commits
    beside the other workers.
    """

    def __init__(self, out: str | os.PathLike, frame_shape, backend: str, fps: float,
                 flush_seconds: float = 1.0, extra: dict | None = None, frame_encoding: str | None = None,
                 shared: bool = False):
        self.root = Path(out)
        self.frame_shape = tuple(int(x) for x in frame_shape)
        self.flush_every = max(1, int(round(fps * flush_seconds)))
        if frame_encoding not in (None, *FRAME_ENCODINGS):
            raise DatasetError(f"frame encoding must be one of {', '.join(FRAME_ENCODINGS)}, got {frame_encoding!r}")
        self.extra, self._lock = dict(extra or {}), None
        if not shared:
            prepare_folder(self.root)
            self._lock = WriterLock(self.root)
        try:
            self.manifest = self._open(backend, fps, frame_encoding, tidy_up=not shared)
        except BaseException:
            self._release()
            raise
        self.buffer, self.changes = FrameBuffer(), Changes()
        self._chunks: list[dict] = []
        self._episode: dict | None = None
        self.episode_tags: dict = {}       # noted in each new episode's record (collect: its condition)
        self.first_episode = 0             # added to the loop's episode numbers (a resumed lockstep recording)
        self._fps = fps
        self._step, self.new_frames, self._failed = 0, 0, False
        self.frames_wanted: int | None = None     # frames this recording still means to write (disk-full message)

    def _open(self, backend: str, fps: float, encoding: str | None, tidy_up: bool) -> dict:
        if not (self.root / MANIFEST).exists():
            if tidy_up:
                tidy(self.root)
            manifest = new_manifest(backend, self.frame_shape, fps)
            manifest["frame_encoding"] = encoding or "raw"
            return manifest
        manifest = resume_manifest(self.root, backend, self.frame_shape, self.extra.get("view"))
        stored = manifest.get("frame_encoding", "raw")
        if encoding not in (None, stored):
            raise DatasetError(f"{self.root}: holds {stored} frames, this recording asks for {encoding}; "
                               "choose another --out")
        if tidy_up:
            verify_totals(self.root, manifest)
            tidy(self.root, manifest)
            merge_leftover_chunks(self.root, manifest)
        return manifest

    @property
    def next_episode(self) -> int:
        eps = self.manifest["episodes"]
        return (max(e["episode"] for e in eps) + 1) if eps else 0

    @property
    def frames_recorded(self) -> int:
        """Frames in the dataset (as last committed) plus those buffered here."""
        return self.manifest["counts"]["frames"] + len(self.buffer)

    # -- observer hooks ---------------------------------------------------------------
    def lane(self) -> DatasetRecorder:
        """A recorder of another episode driven at the same time (:mod:`~e2e_course.drive.lockstep`):
        its own buffer and episode, committing to the same dataset beside this one (whose writer
        lock covers it), with the same settings, tags and episode numbering."""
        twin = DatasetRecorder(self.root, self.frame_shape, self.manifest["backend"], self._fps, extra=self.extra,
                               frame_encoding=frame_encoding(self.manifest), shared=True)
        twin.flush_every, twin.episode_tags, twin.first_episode = self.flush_every, self.episode_tags, self.first_episode
        twin.frames_wanted = self.frames_wanted
        return twin

    def episode_start(self, summary, obs) -> None:
        if obs.frame.shape != self.frame_shape:
            raise DatasetError(f"backend frame {obs.frame.shape} does not match recorder {self.frame_shape}")
        self.start_episode(self.first_episode + int(summary.episode), summary.seed, self.episode_tags)

    def start_episode(self, episode: int, seed, tags: dict) -> None:
        self._episode = {"episode": episode, "seed": seed, "frames": 0,
                         "collisions": 0, "lane_departures": 0, "per_strategy": {}, **tags}
        self._step = 0

    def step(self, obs, decision, next_obs) -> None:
        self.record(obs.frame, decision.target, obs.status, decision.strategy, decision.controls)
        self.count_outcome(*departures(next_obs.status))

    def count_outcome(self, collided: int, departed: int) -> None:
        """A step done: its collision and lane departure counted (the next frame is the next step)."""
        self._step += 1
        self._episode["collisions"] += collided
        self._episode["lane_departures"] += departed
        self.changes.collisions += collided
        self.changes.departures += departed

    def record(self, frame, label, status, strategy: str, executed, lateral_offset: float | None = None,
               step: int | None = None) -> None:
        """Buffer one frame with its label; flushes every ``flush_seconds``. ``lateral_offset``
        overrides the status's (a side camera sees the road from a shifted place); ``step``
        the step number (another camera's frame of the same instant)."""
        row = meta_row(self._episode["episode"], self._episode["seed"], self._step if step is None else step,
                       status, strategy, executed, lateral_offset)
        self.add(frame, (label.steering, label.throttle), row)

    def add(self, frame, controls: tuple, row: tuple) -> None:
        """Buffer a frame with its (steering, throttle) label and metadata row."""
        self.buffer.add(frame, controls, row)
        if len(self.buffer) >= self.flush_every:
            self.flush()

    def episode_end(self, summary) -> None:
        self.flush()
        self.compact()

    def close(self) -> None:
        """Write what is buffered and let other recordings use the folder."""
        try:
            self.flush()
            self.compact()
        finally:
            self._release()

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    # -- writing ------------------------------------------------------------------------
    def flush(self) -> None:
        """Write buffered frames as a chunk shard, then commit it in the manifest."""
        if self._failed or not (len(self.buffer) or self.changes):
            return
        added = []
        with self._writing():
            if len(self.buffer):
                frames, controls, meta = self.buffer.take()
                chunk = write_chunk(self.root, frames, controls, meta, frame_encoding(self.manifest))
                self._chunks.append(chunk)
                added.append({k: chunk[k] for k in ("name", "frames")})
                add_counts(self.changes.counts, meta)
                add_counts(self._episode, meta)
                self.new_frames += len(meta)
            self._commit(added)
        if sum(c["frames"] for c in self._chunks) >= SHARD_FRAMES:
            self.compact()

    def compact(self) -> None:
        """Merge this writer's chunks into one shard (a lone chunk too: a shard is what a finished episode
    leaves): write it, point the manifest at it, delete them."""
        chunks, self._chunks = self._chunks, []
        if self._failed or not chunks:
            return
        encoding = frame_encoding(self.manifest)
        with self._writing():
            entry = write_shard(self.root, encoding, chunks, shard_number(self.manifest))
            self._commit([], ({c["name"] for c in chunks}, entry))
        delete_shard_files(self.root, encoding, [c["name"] for c in chunks])

    def _commit(self, added: list, merged: tuple | None = None) -> None:
        """Apply this writer's changes to the manifest on disk, under the manifest lock."""
        with manifest_lock(self.root):
            path = self.root / MANIFEST
            manifest = read_manifest(self.root) if path.exists() else self.manifest
            manifest.setdefault("settings", {}).update(self.extra)
            if merged is not None and not replace_shards(manifest, *merged):
                delete_shard_files(self.root, frame_encoding(manifest), [merged[1]["name"]])
            manifest["shards"] += added
            self.changes.apply(manifest, self._episode)
            write_manifest(self.root, manifest)
        self.manifest, self.changes = manifest, Changes()

    @contextmanager
    def _writing(self):
        """A full disk or a folder turned read-only: one line naming the folder and the bytes needed;
        the recorder writes nothing more (what the manifest lists stays readable)."""
        try:
            yield
        except OSError as exc:
            if exc.errno not in WRITE_ERRORS:
                raise
            self._failed = True
            per_frame = int(np.prod(self.frame_shape)) + 8 + META_DTYPE.itemsize
            to_go = max(self.frames_wanted or 0, 1) - self.new_frames
            raise write_failure(self.root, exc, max(to_go, 1) * per_frame,
                                self.manifest["counts"]["frames"]) from None
