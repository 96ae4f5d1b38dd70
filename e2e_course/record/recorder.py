"""Record frames and labels to a dataset folder (format: datasets/README.md; notebook 01).

:class:`DatasetRecorder` is an observer of the closed loop, built from four small pieces:

* :func:`prepare_folder` refuses a folder that is not a dataset and removes what a crash left;
* :func:`new_manifest` / :func:`resume_manifest` start or continue the manifest (the commit point);
* :class:`FrameBuffer` holds the last second of driving in memory;
* :func:`write_chunk` and :func:`compact` put it on disk: every ``flush_seconds`` of driving
  the buffer becomes a small chunk shard (temp file, fsync, rename), then the manifest is
  rewritten the same way, so a crash or Ctrl-C loses at most that interval; at each episode
  end the chunks are merged into one shard, again by rename.

Recording again into the same folder resumes the same dataset.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from .._version import __version__
from ..data.dataset import (
    FRAME_ENCODINGS,
    MANIFEST,
    META_DTYPE,
    SCHEMA_VERSION,
    SHARD_DIR,
    STRATEGIES,
    DatasetError,
    encode_frames,
    frame_encoding,
    read_manifest,
    shard_paths,
)
from ..drive.loop import Observer
from ..files import atomic_save_npy, atomic_write_json, fsync_dir

UNITS = {"steering": "-100 (left) .. 100 (right)", "throttle": "-60 (full brake) .. 60 (full throttle)",
         "speed": "m/s", "lateral_offset": "m, + = right of lane centre", "heading_error": "rad",
         "time": "s (simulated)"}


# -- the folder and its manifest --------------------------------------------------------------
def prepare_folder(root: Path) -> None:
    """Create ``root/shards`` and check it can be written; refuse a non-empty non-dataset folder."""
    if root.exists() and not root.is_dir():
        raise DatasetError(f"{root}: exists and is not a folder")
    if root.is_dir() and not (root / MANIFEST).exists() and \
            any(p for p in root.iterdir() if not _empty_shards(p) and p.name != LOCK):
        raise DatasetError(f"{root}: folder is not empty and holds no dataset ({MANIFEST}); "
                           "refusing to write into it")
    try:
        (root / SHARD_DIR).mkdir(parents=True, exist_ok=True)
        probe = root / SHARD_DIR / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise DatasetError(f"{root}: output folder cannot be written ({exc.strerror or exc})") from None


LOCK = ".writer.lock"


def acquire_writer_lock(root: Path) -> Path:
    """A file that marks ``root`` as being written by this process; a second writer (another
    collect, another worker given the same folder) is refused before it writes anything."""
    lock = root / LOCK
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            pid = _lock_owner(lock)
            if pid is not None and pid != os.getpid() and _alive(pid):
                raise DatasetError(f"{root}: being written by another recording (process {pid}); wait for it "
                                   "to finish or choose another --out") from None
            lock.unlink(missing_ok=True)        # left by a run that died: take it over
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return lock
    raise DatasetError(f"{root}: cannot take the writer lock {lock}")


def _lock_owner(lock: Path) -> int | None:
    try:
        return int(lock.read_text().strip())
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _empty_shards(path: Path) -> bool:
    """The empty shards folder a recording that stored nothing leaves behind."""
    return path.name == SHARD_DIR and path.is_dir() and not any(path.iterdir())


def new_manifest(backend: str, frame_shape, fps: float) -> dict:
    return {"schema_version": SCHEMA_VERSION, "backend": backend, "frame_shape": list(frame_shape),
            "frame_dtype": "uint8", "fps": fps, "units": UNITS, "strategies": list(STRATEGIES),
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


def remove_orphans(root: Path, manifest: dict) -> None:
    """Delete temp files and chunks a crash left behind that the manifest does not list."""
    encoding = frame_encoding(manifest)
    known = {p.name for s in manifest["shards"] for p in shard_paths(root, s["name"], encoding).values()}
    for p in (root / SHARD_DIR).iterdir():
        if p.name not in known:
            p.unlink()


def write_manifest(root: Path, manifest: dict) -> None:
    manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    manifest["package_version"] = __version__
    atomic_write_json(root / MANIFEST, manifest)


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
    arrays as written under ``"arrays"``, which :func:`compact` merges without reading them back)."""
    name = f"chunk-{time.time_ns():x}"
    paths = shard_paths(root, name, encoding)
    arrays = {"frames": frames, "controls": controls, "meta": meta}
    if encoding == "png":
        arrays["frames"], arrays["offsets"] = encode_frames(frames)
    for key, array in arrays.items():
        atomic_save_npy(paths[key], array, sync_dir=False)
    fsync_dir(root / SHARD_DIR)       # the three renames, before the manifest names them
    return {"name": name, "frames": len(frames), "arrays": arrays}


def compact(root: Path, manifest: dict, chunks: list[dict]) -> None:
    """Merge ``chunks`` into one shard: write it, point the manifest at it, then delete the chunks."""
    encoding = frame_encoding(manifest)
    parts = [shard_paths(root, c["name"], encoding) for c in chunks]
    n_shards = len([s for s in manifest["shards"] if s["name"].startswith("shard-")])
    name = f"shard-{n_shards:05d}-{time.time_ns():x}"
    out = shard_paths(root, name, encoding)
    for key in out:
        pieces = [c["arrays"][key] if "arrays" in c else np.load(p[key], allow_pickle=False)
                  for c, p in zip(chunks, parts)]
        if key == "offsets":          # each chunk's offsets start at 0: shift them along the merged blob
            starts = np.cumsum([0] + [int(p[-1]) for p in pieces[:-1]])
            pieces = [pieces[0]] + [p[1:] + s for p, s in zip(pieces[1:], starts[1:])]
        atomic_save_npy(out[key], np.concatenate(pieces), sync_dir=False)
    fsync_dir(root / SHARD_DIR)
    names = {c["name"] for c in chunks}
    first = next(i for i, s in enumerate(manifest["shards"]) if s["name"] in names)
    manifest["shards"] = [s for s in manifest["shards"] if s["name"] not in names]
    manifest["shards"].insert(first, {"name": name, "frames": sum(c["frames"] for c in chunks)})
    write_manifest(root, manifest)
    for p in parts:
        for f in p.values():
            f.unlink(missing_ok=True)


def meta_row(episode: int, seed, step: int, status, strategy: str, executed, lateral_offset=None) -> tuple:
    """One frame's metadata row (``META_DTYPE``'s fields, in order)."""
    lat = status.lateral_offset if lateral_offset is None else lateral_offset
    return (episode, -1 if seed is None else seed, step, status.time, STRATEGIES.index(strategy), status.speed,
            np.nan if lat is None else lat, np.nan if status.heading_error is None else status.heading_error,
            -1 if status.lane_index is None else status.lane_index, executed.steering, executed.throttle)


def departures(status) -> tuple[int, int]:
    """(collision, unintended lane departure) of a step's outcome, 0 or 1 each."""
    return int(status.collided), int(status.out_of_lane and not status.collided)


def count_frames(manifest: dict, episode: dict, meta: np.ndarray) -> None:
    """Add a chunk's frames to the manifest's and the episode's per-strategy counts."""
    manifest["counts"]["frames"] += len(meta)
    episode["frames"] += len(meta)
    for k, n in zip(*np.unique(meta["strategy"], return_counts=True)):
        name = STRATEGIES[int(k)]
        for counts in (manifest["counts"]["per_strategy"], episode["per_strategy"]):
            counts[name] = counts.get(name, 0) + int(n)


# -- the observer ---------------------------------------------------------------------------------
class DatasetRecorder(Observer):
    """Observer that writes every step's frame and label to ``out``.

    ``frame_shape`` and ``backend`` (and ``extra["view"]``) must match an existing dataset at
    ``out`` (then it resumes); ``extra`` lands in the manifest's settings (scenario, view,
    label mode, strategy mix). Other observers add frames with :meth:`record` (side cameras).
    """

    def __init__(self, out: str | os.PathLike, frame_shape, backend: str, fps: float,
                 flush_seconds: float = 1.0, shard_frames: int = 2048, extra: dict | None = None,
                 frame_encoding: str | None = None):
        self.root = Path(out)
        self.frame_shape = tuple(int(x) for x in frame_shape)
        self.flush_every = max(1, int(round(fps * flush_seconds)))
        self.shard_frames = shard_frames
        prepare_folder(self.root)
        self._lock = acquire_writer_lock(self.root)
        view = (extra or {}).get("view")
        if frame_encoding not in (None, *FRAME_ENCODINGS):
            raise DatasetError(f"frame encoding must be one of {', '.join(FRAME_ENCODINGS)}, got {frame_encoding!r}")
        if (self.root / MANIFEST).exists():
            self.manifest = resume_manifest(self.root, backend, self.frame_shape, view)
            stored = self.manifest.get("frame_encoding", "raw")
            if frame_encoding not in (None, stored):
                raise DatasetError(f"{self.root}: holds {stored} frames, this recording asks for {frame_encoding}; "
                                   "choose another --out")
            remove_orphans(self.root, self.manifest)
        else:
            self.manifest = new_manifest(backend, self.frame_shape, fps)
            self.manifest["frame_encoding"] = frame_encoding or "raw"
        self.manifest.setdefault("settings", {}).update(extra or {})
        self.buffer = FrameBuffer()
        self._chunks = self._unfinished_chunks()
        self._episode: dict | None = None
        self.episode_tags: dict = {}       # noted in each new episode's record (collect: its condition)
        self._step = 0

    def _unfinished_chunks(self) -> list[dict]:
        """The trailing chunk shards (a crashed run's chunks get compacted too)."""
        chunks = []
        for entry in reversed(self.manifest["shards"]):
            if not entry["name"].startswith("chunk-"):
                break
            chunks.insert(0, entry)
        return chunks

    @property
    def next_episode(self) -> int:
        eps = self.manifest["episodes"]
        return (max(e["episode"] for e in eps) + 1) if eps else 0

    @property
    def frames_recorded(self) -> int:
        return self.manifest["counts"]["frames"] + len(self.buffer)

    # -- observer hooks ---------------------------------------------------------------
    def episode_start(self, summary, obs) -> None:
        if obs.frame.shape != self.frame_shape:
            raise DatasetError(f"backend frame {obs.frame.shape} does not match recorder {self.frame_shape}")
        self.start_episode(int(summary.episode), summary.seed, self.episode_tags)

    def start_episode(self, episode: int, seed, tags: dict) -> None:
        self._episode = {"episode": episode, "seed": seed, "frames": 0,
                         "collisions": 0, "lane_departures": 0, "per_strategy": {}, **tags}
        self.manifest["episodes"].append(self._episode)
        if seed is not None:
            self.manifest["seeds"].append(int(seed))
        self._step = 0

    def step(self, obs, decision, next_obs) -> None:
        self.record(obs.frame, decision.target, obs.status, decision.strategy, decision.controls)
        self.count_outcome(*departures(next_obs.status))

    def count_outcome(self, collided: int, departed: int) -> None:
        """A step done: its collision and lane departure counted (the next frame is the next step)."""
        self.last_step, self._step = self._step, self._step + 1
        self._episode["collisions"] += collided
        self._episode["lane_departures"] += departed
        self.manifest["collisions"] += collided
        self.manifest["unintended_lane_departures"] += departed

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
        self.flush()
        self.compact()
        if self._lock is not None:
            self._lock.unlink(missing_ok=True)
            self._lock = None

    # -- writing ------------------------------------------------------------------------
    def flush(self) -> None:
        """Write buffered frames as a chunk shard, then commit it in the manifest."""
        if not len(self.buffer):
            return
        frames, controls, meta = self.buffer.take()
        chunk = write_chunk(self.root, frames, controls, meta, frame_encoding(self.manifest))
        entry = {k: chunk[k] for k in ("name", "frames")}
        self.manifest["shards"].append(entry)
        self._chunks.append(chunk)
        count_frames(self.manifest, self._episode, meta)
        write_manifest(self.root, self.manifest)
        if sum(c["frames"] for c in self._chunks) >= self.shard_frames:
            self.compact()

    def compact(self) -> None:
        if len(self._chunks) > 1:
            compact(self.root, self.manifest, self._chunks)
        self._chunks = []
