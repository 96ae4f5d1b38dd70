"""Record frames and labels to a dataset folder (format: datasets/README.md; notebook 01).

:class:`DatasetRecorder` is an observer of the closed loop. Every ``flush_seconds`` of
driving it writes the buffered frames as a small chunk shard (temp file, fsync, rename)
and then the manifest the same way, so a crash or Ctrl-C loses at most that interval.
At each episode end (and every ``shard_frames`` frames) the chunks are compacted into one
shard, again by rename, so a paper-scale dataset has tens of files, not thousands.
Recording again into the same folder resumes the same dataset.
"""
from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from . import __version__
from .dataset import (MANIFEST, META_DTYPE, SCHEMA_VERSION, SHARD_DIR, STRATEGIES,
                      DatasetError, read_manifest, shard_paths)
from .loop import Observer

UNITS = {"steering": "-100 (left) .. 100 (right)", "throttle": "-60 (full brake) .. 60 (full throttle)",
         "speed": "m/s", "lateral_offset": "m, + = right of lane centre", "heading_error": "rad",
         "time": "s (simulated)"}


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, writer, sync_dir: bool = True) -> None:
    """Write via ``writer(fileobj)`` to a temp file beside ``path``, fsync, then rename
    (``sync_dir=False`` leaves the folder's fsync to the caller, once for several files)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            writer(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    if sync_dir:
        _fsync_dir(path.parent)


def atomic_save_npy(path: Path, array: np.ndarray, sync_dir: bool = True) -> None:
    atomic_write_bytes(path, lambda f: np.save(f, array, allow_pickle=False), sync_dir)


def atomic_write_json(path: Path, obj) -> None:
    atomic_write_bytes(path, lambda f: f.write(json.dumps(obj, indent=1).encode()))


class DatasetRecorder(Observer):
    """Observer that writes every step's frame and label to ``out``.

    ``frame_shape`` and ``backend`` must match an existing dataset at ``out`` (then it
    resumes); ``extra`` lands in the manifest (scenario and view settings, label mode).
    """

    def __init__(self, out: str | os.PathLike, frame_shape, backend: str, fps: float,
                 flush_seconds: float = 1.0, shard_frames: int = 2048, extra: dict | None = None):
        self.root = Path(out)
        self.frame_shape = tuple(int(x) for x in frame_shape)
        self.flush_every = max(1, int(round(fps * flush_seconds)))
        self.shard_frames = shard_frames
        self._prepare_folder()
        if (self.root / MANIFEST).exists():
            self.manifest = read_manifest(self.root)
            if tuple(self.manifest["frame_shape"]) != self.frame_shape:
                raise DatasetError(f"{self.root / MANIFEST}: existing dataset has frame_shape "
                                   f"{self.manifest['frame_shape']}, this recording makes {list(self.frame_shape)}; "
                                   "choose another --out")
            if self.manifest["backend"] != backend:
                raise DatasetError(f"{self.root / MANIFEST}: existing dataset is from backend "
                                   f"{self.manifest['backend']!r}, not {backend!r}; choose another --out")
            self._remove_orphans()
        else:
            self.manifest = {
                "schema_version": SCHEMA_VERSION, "backend": backend, "frame_shape": list(self.frame_shape),
                "frame_dtype": "uint8", "fps": fps, "units": UNITS, "strategies": list(STRATEGIES),
                "package_version": __version__, "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
                "shards": [], "episodes": [], "counts": {"frames": 0, "per_strategy": {}},
                "seeds": [], "collisions": 0, "unintended_lane_departures": 0,
            }
        if extra:
            self.manifest.setdefault("settings", {}).update(extra)
        self._buf_frames, self._buf_controls, self._buf_meta = [], [], []
        self._chunks: list[dict] = []          # chunk shards of the series being written
        for entry in reversed(self.manifest["shards"]):      # a crashed run's chunks get compacted too
            if not entry["name"].startswith("chunk-"):
                break
            self._chunks.insert(0, entry)
        self._episode: dict | None = None
        self._step = 0

    # -- folder handling -------------------------------------------------------------
    def _prepare_folder(self) -> None:
        root = self.root
        if root.exists() and not root.is_dir():
            raise DatasetError(f"{root}: exists and is not a folder")
        if root.is_dir() and not (root / MANIFEST).exists() and any(root.iterdir()):
            raise DatasetError(f"{root}: folder is not empty and holds no dataset ({MANIFEST}); "
                               "refusing to write into it")
        try:
            (root / SHARD_DIR).mkdir(parents=True, exist_ok=True)
            probe = root / SHARD_DIR / ".write-test"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise DatasetError(f"{root}: output folder cannot be written ({exc.strerror or exc})") from None

    def _remove_orphans(self) -> None:
        """Delete temp files and chunks a crash left behind that the manifest does not list."""
        known = {p.name for s in self.manifest["shards"] for p in shard_paths(self.root, s["name"]).values()}
        for p in (self.root / SHARD_DIR).iterdir():
            if p.name not in known:
                p.unlink()

    @property
    def next_episode(self) -> int:
        eps = self.manifest["episodes"]
        return (max(e["episode"] for e in eps) + 1) if eps else 0

    @property
    def frames_recorded(self) -> int:
        return self.manifest["counts"]["frames"] + len(self._buf_frames)

    # -- observer hooks ---------------------------------------------------------------
    def episode_start(self, summary, obs) -> None:
        if obs.frame.shape != self.frame_shape:
            raise DatasetError(f"backend frame {obs.frame.shape} does not match recorder {self.frame_shape}")
        self._episode = {"episode": int(summary.episode), "seed": summary.seed, "frames": 0,
                         "collisions": 0, "lane_departures": 0, "per_strategy": {}}
        self.manifest["episodes"].append(self._episode)
        if summary.seed is not None:
            self.manifest["seeds"].append(int(summary.seed))
        self._step = 0

    def step(self, obs, decision, next_obs) -> None:
        s, label, ex = obs.status, decision.target, decision.controls
        self._buf_frames.append(obs.frame)
        self._buf_controls.append((label.steering, label.throttle))
        self._buf_meta.append((self._episode["episode"], self._episode["seed"] if self._episode["seed"] is not None else -1,
                               self._step, s.time, STRATEGIES.index(decision.strategy), s.speed,
                               np.nan if s.lateral_offset is None else s.lateral_offset,
                               np.nan if s.heading_error is None else s.heading_error,
                               -1 if s.lane_index is None else s.lane_index, ex.steering, ex.throttle))
        self._step += 1
        n = next_obs.status
        self._episode["collisions"] += int(n.collided)
        self._episode["lane_departures"] += int(n.out_of_lane and not n.collided)
        self.manifest["collisions"] += int(n.collided)
        self.manifest["unintended_lane_departures"] += int(n.out_of_lane and not n.collided)
        if len(self._buf_frames) >= self.flush_every:
            self.flush()

    def episode_end(self, summary) -> None:
        self.flush()
        self.compact()

    def close(self) -> None:
        self.flush()
        self.compact()

    # -- writing ------------------------------------------------------------------------
    def flush(self) -> None:
        """Write buffered frames as a chunk shard, then commit it in the manifest."""
        if not self._buf_frames:
            return
        frames = np.stack(self._buf_frames).astype(np.uint8, copy=False)
        controls = np.asarray(self._buf_controls, np.float32)
        meta = np.array(self._buf_meta, dtype=META_DTYPE)
        name = f"chunk-{time.time_ns():x}"
        paths = shard_paths(self.root, name)
        for key, array in (("frames", frames), ("controls", controls), ("meta", meta)):
            atomic_save_npy(paths[key], array, sync_dir=False)
        _fsync_dir(self.root / SHARD_DIR)       # the three renames, before the manifest names them
        entry = {"name": name, "frames": len(frames)}
        self.manifest["shards"].append(entry)
        self._chunks.append(entry)
        self._count(meta)
        self._buf_frames, self._buf_controls, self._buf_meta = [], [], []
        self._write_manifest()
        if sum(c["frames"] for c in self._chunks) >= self.shard_frames:
            self.compact()

    def _count(self, meta: np.ndarray) -> None:
        counts = self.manifest["counts"]
        counts["frames"] += len(meta)
        self._episode["frames"] += len(meta)
        for k, n in zip(*np.unique(meta["strategy"], return_counts=True)):
            name = STRATEGIES[int(k)]
            counts["per_strategy"][name] = counts["per_strategy"].get(name, 0) + int(n)
            self._episode["per_strategy"][name] = self._episode["per_strategy"].get(name, 0) + int(n)

    def compact(self) -> None:
        """Merge the current chunk shards into one shard (rename, manifest, then delete chunks)."""
        if len(self._chunks) <= 1:
            self._chunks = []
            return
        parts = [shard_paths(self.root, c["name"]) for c in self._chunks]
        name = f"shard-{len([s for s in self.manifest['shards'] if s['name'].startswith('shard-')]):05d}-{time.time_ns():x}"
        out = shard_paths(self.root, name)
        for key in ("frames", "controls", "meta"):
            atomic_save_npy(out[key], np.concatenate([np.load(p[key], allow_pickle=False) for p in parts]),
                            sync_dir=False)
        _fsync_dir(self.root / SHARD_DIR)
        names = {c["name"] for c in self._chunks}
        i = next(i for i, s in enumerate(self.manifest["shards"]) if s["name"] in names)
        total = sum(c["frames"] for c in self._chunks)
        self.manifest["shards"] = [s for s in self.manifest["shards"] if s["name"] not in names]
        self.manifest["shards"].insert(i, {"name": name, "frames": total})
        self._write_manifest()
        for p in parts:
            for f in p.values():
                f.unlink(missing_ok=True)
        self._chunks = []

    def _write_manifest(self) -> None:
        self.manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        self.manifest["package_version"] = __version__
        atomic_write_json(self.root / MANIFEST, self.manifest)
