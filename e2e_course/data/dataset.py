"""The dataset on disk: ``.npy`` shards plus a JSON manifest (format: datasets/README.md).

Written by :class:`e2e_course.record.recorder.DatasetRecorder`, read here; taught in notebook 07 (the appendix).
Everything loads with ``allow_pickle=False`` and frames are memory-mapped, so a paper-scale
dataset (85,000 frames, under 4 GB) is never read into memory at once.
"""
from __future__ import annotations

import bisect
import glob
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CourseError

SCHEMA_VERSION = 1
MANIFEST = "manifest.json"
SHARD_DIR = "shards"
# New names go at the end: a frame's strategy is stored as its index in this tuple.
PAPER_STRATEGIES = ("lane_center", "recovery", "braking")       # the paper's three ways to drive, in its mix
SOURCES = ("human", "model", "side_camera", "dagger", "takeover")   # labels no strategy made: who or what gave them
FRAME_TAGS = PAPER_STRATEGIES + SOURCES       # a frame's tag; this order is part of the dataset format

# Per-frame metadata, one structured row per frame (no object fields, so no pickle).
META_DTYPE = np.dtype([
    ("episode", "<i4"),             # episode number within the dataset
    ("seed", "<i8"),                # reset seed of that episode
    ("step", "<i4"),                # step within the episode
    ("time", "<f4"),                # simulated seconds since the episode start
    ("strategy", "u1"),             # its tag: index into FRAME_TAGS
    ("speed", "<f4"),               # m/s
    ("lateral_offset", "<f4"),      # m from the lane centre, positive = right
    ("heading_error", "<f4"),       # rad, vehicle heading minus lane heading
    ("lane_index", "i1"),
    ("executed_steering", "<f4"),   # what was sent to the car (paper units)
    ("executed_throttle", "<f4"),
])


class DatasetError(CourseError, ValueError):
    """A dataset folder, manifest or shard that is not what the course expects."""


FRAME_ENCODINGS = ("raw", "png")       # raw: (n, H, W, 3) arrays, memory-mapped; png: one PNG per frame


def shard_paths(root: Path, name: str, encoding: str = "raw") -> dict[str, Path]:
    """The files of one shard; a PNG shard has its frames as one byte blob plus their offsets."""
    base = Path(root) / SHARD_DIR / name
    keys = ("frames", "controls", "meta") + (("offsets",) if encoding == "png" else ())
    return {k: base.with_name(f"{name}.{k}.npy") for k in keys}


def frame_encoding(manifest: dict) -> str:
    return manifest.get("frame_encoding", "raw")


class EncodedFrames:
    """A shard's PNG-encoded frames read like an array of frames: ``len``, ``[j]`` (decoded on access),
    ``shape`` and ``dtype``. PNG is lossless, so a frame comes back exactly as it was recorded."""

    def __init__(self, blob: np.ndarray, offsets: np.ndarray, frame_shape):
        self.blob, self.offsets, self.frame_shape = blob, offsets, tuple(frame_shape)
        self.dtype, self.shape = np.dtype(np.uint8), (len(offsets) - 1, *self.frame_shape)

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def __getitem__(self, j: int) -> np.ndarray:
        import cv2
        data = np.asarray(self.blob[self.offsets[j]:self.offsets[j + 1]])
        frame = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)      # the bytes as stored: no colour conversion
        if frame is None or frame.shape != self.frame_shape:
            raise DatasetError(f"frame {j}: corrupt PNG data in its shard")
        return frame


def encode_frames(frames: np.ndarray, level: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(blob, offsets) of frames as PNGs (RGB bytes kept as they are; cv2 never converts them)."""
    import cv2
    parts = []
    for f in frames:
        ok, png = cv2.imencode(".png", np.ascontiguousarray(f), [cv2.IMWRITE_PNG_COMPRESSION, level])
        if not ok:
            raise DatasetError("a frame could not be PNG-encoded")
        parts.append(png.ravel())
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(np.int64)
    return (np.concatenate(parts) if parts else np.zeros(0, np.uint8)), offsets


def read_manifest(root: str | os.PathLike) -> dict:
    root = Path(root)
    path = root / MANIFEST
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder (expected a dataset folder with {MANIFEST})")
    if not path.is_file():
        raise DatasetError(f"{root}: not a dataset (no {MANIFEST}); make one with `e2e-course collect --out {root}`")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: corrupt manifest ({exc})") from None
    if manifest.get("schema_version") != SCHEMA_VERSION:
        raise DatasetError(f"{path}: schema_version {manifest.get('schema_version')!r}, "
                           f"this course reads version {SCHEMA_VERSION}")
    for key in ("frame_shape", "shards", "backend"):
        if key not in manifest:
            raise DatasetError(f"{path}: missing field {key!r}")
    return manifest


def read_manifest_if_any(root) -> dict | None:
    """:func:`read_manifest`, or None when nothing is recorded at ``root`` yet."""
    return read_manifest(root) if (Path(root) / MANIFEST).is_file() else None


def check_totals(root, manifest: dict, meta: np.ndarray) -> None:
    """The manifest's totals against the frames its shards hold (``meta``: their metadata rows):
    ``counts.frames``, ``counts.per_strategy`` and each episode's ``frames``. A total that does
    not match (a hand-edited or corrupt manifest) is a one-line error naming the field."""
    where = Path(root) / MANIFEST
    counts = manifest.get("counts", {})
    if counts.get("frames") != len(meta):
        raise DatasetError(f"{where}: counts.frames is {counts.get('frames')!r} but the shards hold {len(meta)} "
                           "frames; the manifest was edited or is corrupt")
    names, per = np.unique(meta["strategy"], return_counts=True)
    derived = {FRAME_TAGS[int(k)]: int(n) for k, n in zip(names, per)}
    stored = counts.get("per_strategy", {})
    for name in sorted(set(derived) | set(stored)):
        if stored.get(name, 0) != derived.get(name, 0):
            raise DatasetError(f"{where}: counts.per_strategy.{name} is {stored.get(name, 0)!r} but the shards hold "
                               f"{derived.get(name, 0)} such frames; the manifest was edited or is corrupt")
    episodes, per = np.unique(meta["episode"], return_counts=True)
    held = dict(zip(episodes.tolist(), per.tolist()))
    for e in manifest.get("episodes", []):
        if e.get("frames", 0) != held.get(e.get("episode"), 0):
            raise DatasetError(f"{where}: episodes[episode={e.get('episode')}].frames is {e.get('frames')!r} but the "
                               f"shards hold {held.get(e.get('episode'), 0)} of its frames; the manifest was edited "
                               "or is corrupt")


def verify_totals(root, manifest: dict) -> None:
    """:func:`check_totals` reading only the shards' metadata files."""
    encoding = frame_encoding(manifest)
    metas = [_load(shard_paths(root, s["name"], encoding)["meta"], mmap=False) for s in manifest["shards"]]
    check_totals(root, manifest, np.concatenate(metas) if metas else np.zeros(0, META_DTYPE))


def _load(path: Path, mmap: bool) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f"{path}: shard file missing")
    try:
        return np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise DatasetError(f"{path}: corrupt or truncated shard ({exc})") from None


@dataclass
class Shard:
    name: str
    frames: np.ndarray      # (n, H, W, 3) uint8, memory-mapped
    controls: np.ndarray    # (n, 2) float32, [steering, throttle] labels in paper units
    meta: np.ndarray        # (n,) META_DTYPE
    root: Path = Path(".")  # the dataset folder it belongs to


class DrivingDataset:
    """A recorded dataset: ``len(ds)`` frames, ``ds.frame(i)``, ``ds.controls``, ``ds.meta``.

    ``root`` is a dataset folder or a list of them, read as one dataset (their frame shape,
    backend and view must agree; episode numbers are offset so episodes stay distinct).
    ``controls`` and ``meta`` are concatenated in memory (a few MB at paper scale); frames
    stay memory-mapped per shard and are fetched with :meth:`frame` / :meth:`frames_at`.
    """

    def __init__(self, root, mmap: bool = True):
        self.roots = [Path(r) for r in (root if isinstance(root, (list, tuple)) else [root])]
        if not self.roots:
            raise DatasetError("no dataset folder given")
        manifests = [read_manifest(r) for r in self.roots]
        self.root = self.roots[0]
        self.manifest = manifests[0] if len(manifests) == 1 else merge_manifests(self.roots, manifests)
        self.frame_shape = tuple(self.manifest["frame_shape"])
        self.shards: list[Shard] = []
        offset = 0
        for root, manifest in zip(self.roots, manifests):
            shards = [self._open_shard(root, entry, mmap) for entry in manifest["shards"]]
            check_totals(root, manifest, np.concatenate([s.meta for s in shards]) if shards
                         else np.zeros(0, META_DTYPE))
            for shard in shards:
                shard.meta["episode"] += offset
            offset += 1 + max((e["episode"] for e in manifest["episodes"]), default=-1)
            self.shards += shards
        sizes = [len(s.controls) for s in self.shards]
        self._starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.controls = (np.concatenate([s.controls for s in self.shards]) if self.shards
                         else np.zeros((0, 2), np.float32))
        self.meta = (np.concatenate([s.meta for s in self.shards]) if self.shards
                     else np.zeros(0, META_DTYPE))

    def _open_shard(self, root: Path, entry: dict, mmap: bool) -> Shard:
        name, n = entry["name"], int(entry["frames"])
        encoding = frame_encoding(read_manifest(root)) if len(self.roots) > 1 else frame_encoding(self.manifest)
        paths = shard_paths(root, name, encoding)
        frames = _load(paths["frames"], mmap)
        if encoding == "png":
            frames = EncodedFrames(frames, _load(paths["offsets"], mmap=False), self.frame_shape)
        controls = _load(paths["controls"], mmap=False)
        meta = _load(paths["meta"], mmap=False)
        if frames.dtype != np.uint8 or frames.shape[1:] != self.frame_shape:
            raise DatasetError(f"{paths['frames']}: frames {frames.dtype} {frames.shape[1:]}, "
                               f"expected uint8 {self.frame_shape} (manifest frame_shape)")
        if controls.dtype != np.float32 or controls.ndim != 2 or controls.shape[1] != 2:
            raise DatasetError(f"{paths['controls']}: controls {controls.dtype} {controls.shape}, expected float32 (n, 2)")
        if meta.dtype != META_DTYPE:
            raise DatasetError(f"{paths['meta']}: metadata fields {meta.dtype.names}, expected {META_DTYPE.names}")
        if not (len(frames) == len(controls) == len(meta) == n):
            raise DatasetError(f"{paths['frames'].parent}/{name}.*: lengths frames={len(frames)} "
                               f"controls={len(controls)} meta={len(meta)}, manifest says {n}")
        bad = ~np.isfinite(controls).all(axis=1) | (np.abs(controls[:, 0]) > 100) | (np.abs(controls[:, 1]) > 60)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DatasetError(f"{paths['controls']}: index {i}: label {controls[i].tolist()} is NaN or out of "
                               "range (steering -100..100, throttle -60..60)")
        return Shard(name, frames, controls, meta, root)

    def __len__(self) -> int:
        return int(self._starts[-1])

    def folder_of_frames(self) -> np.ndarray:
        """Per frame, the position of its folder in :attr:`roots` (0 for a single folder)."""
        folder = {root: k for k, root in enumerate(self.roots)}
        return np.repeat([folder[s.root] for s in self.shards], np.diff(self._starts)).astype(np.int64)

    def locate(self, i: int) -> tuple[Shard, int]:
        """(shard, index inside it) of global frame ``i``."""
        if not 0 <= i < len(self):
            raise IndexError(f"frame {i} outside dataset of {len(self)} frames")
        k = bisect.bisect_right(self._starts, i) - 1
        return self.shards[k], int(i - self._starts[k])

    def frame(self, i: int) -> np.ndarray:
        shard, j = self.locate(int(i))
        return np.asarray(shard.frames[j])

    def frames_at(self, indices) -> np.ndarray:
        """Frames at global ``indices`` as one (len, H, W, 3) uint8 array."""
        indices = np.asarray(indices, dtype=np.int64)
        out = np.empty((len(indices), *self.frame_shape), np.uint8)
        for n, i in enumerate(indices):
            out[n] = self.frame(i)
        return out

    @property
    def strategies(self) -> np.ndarray:
        """Strategy name of every frame."""
        return np.asarray(FRAME_TAGS)[self.meta["strategy"]]

    @property
    def episodes(self) -> np.ndarray:
        return self.meta["episode"]


def open_dataset(root, mmap: bool = True) -> DrivingDataset:
    """Open and validate a dataset folder (or a list of folders read as one, globs expanded);
    raises :class:`DatasetError` naming the bad file."""
    return DrivingDataset(expand_folders(root), mmap=mmap)


def expand_folders(root) -> list:
    """Folders named by ``root``: one path, a list, or glob patterns (``runs/*/data``), in order."""
    items = root if isinstance(root, (list, tuple)) else [root]
    out = []
    for item in items:
        text = str(item)
        matches = sorted(glob.glob(text)) if any(c in text for c in "*?[") else [text]
        if not matches:
            raise DatasetError(f"{text}: no dataset folder matches this pattern")
        for m in map(Path, matches):
            out += worker_folders(m) or [m]
    return out


def worker_folders(root: Path) -> list:
    """The worker folders of a dataset collected by several processes (``collect --workers``)."""
    path = Path(root) / MANIFEST
    if not path.is_file():
        return []
    try:
        parts = json.loads(path.read_text()).get("parts")
    except json.JSONDecodeError:
        return []
    return [Path(root) / p for p in parts if (Path(root) / p / MANIFEST).is_file()] if parts else []


def merge_manifests(roots: list, manifests: list) -> dict:
    """One manifest for several dataset folders; they must agree on frame shape, backend and view."""
    first = manifests[0]
    for root, m in zip(roots[1:], manifests[1:]):
        for what, get in (("frame_shape", lambda x: list(x["frame_shape"])), ("backend", lambda x: x["backend"]),
                          ("view", dataset_view), ("schema_version", lambda x: x["schema_version"])):
            if get(m) != get(first):
                raise DatasetError(f"{root} cannot be read with {roots[0]}: {what} {get(m)!r} differs from "
                                   f"{get(first)!r}; datasets of different {what} do not mix")
    merged = {k: first[k] for k in ("schema_version", "backend", "frame_shape", "frame_dtype", "fps") if k in first}
    merged["settings"] = {"view": dataset_view(first), "parts": [str(r) for r in roots]}
    for key in ("capture", "label_mode"):          # kept where every part agrees (GTA V's grab, the labels)
        values = [m.get("settings", {}).get(key) for m in manifests]
        if values[0] is not None and all(v == values[0] for v in values):
            merged["settings"][key] = values[0]
    merged["parts"] = [{"root": str(r), "manifest": {k: v for k, v in m.items() if k not in ("created", "updated")}}
                       for r, m in zip(roots, manifests)]
    merged["shards"] = [s for m in manifests for s in m["shards"]]
    merged["episodes"] = [e for m in manifests for e in m["episodes"]]
    merged["seeds"] = [s for m in manifests for s in m["seeds"]]
    merged["counts"] = {"frames": sum(m["counts"]["frames"] for m in manifests), "per_strategy": {}}
    for m in manifests:
        for k, n in m["counts"]["per_strategy"].items():
            merged["counts"]["per_strategy"][k] = merged["counts"]["per_strategy"].get(k, 0) + n
    merged["collisions"] = sum(m.get("collisions", 0) for m in manifests)
    merged["unintended_lane_departures"] = sum(m.get("unintended_lane_departures", 0) for m in manifests)
    return merged


def dataset_view(manifest: dict) -> str:
    """The camera view a dataset was recorded with (``"screen"`` for a GTA V screen grab)."""
    if manifest.get("backend") == "gta":
        return "screen"
    return manifest.get("settings", {}).get("view", "heading")     # datasets before views were stored


def text_histogram(values, bins, width: int = 40, fmt: str = "{:7.1f}") -> str:
    """A histogram as text lines: ``[lo, hi) count ####``."""
    counts, edges = np.histogram(values, bins=bins)
    top = max(int(counts.max()), 1) if len(counts) else 1
    lines = []
    for c, lo, hi in zip(counts, edges[:-1], edges[1:]):
        lines.append(f"  [{fmt.format(lo)}, {fmt.format(hi)}) {int(c):7d} {'#' * int(round(width * c / top))}")
    return "\n".join(lines)
