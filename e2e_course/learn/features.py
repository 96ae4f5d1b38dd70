"""A frozen backbone's features, computed once and cached on disk (notebook 03).

A transfer model's conv stack is frozen, so its output for a given frame never changes:
computing it every epoch is wasted work (``bench/train.py`` measures how much). One ``.npy``
per augmentation variant holds the features of the frames: ``original`` (every frame),
``flip``, ``dark`` and ``flip_dark`` (the training frames). With the Augmenter's probabilities
(flip 0.5, darken 0.3) each epoch draws one variant per frame, so the head sees the same
augmentations, with the same odds, as PilotNet does on the fly; the one difference is that a
cached frame's darkening factor is drawn once (seeded by its index, from the Augmenter's range)
instead of every epoch. The file name is a hash of the dataset manifest, the pre-processing
config, the backbone and its weights' identity, the variant and its darkening range, so
changing any of them is a cache miss; the weights' identity is part of every key, so a cache
written with other weights is never reused.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from ..data.augment import darken, flip, lateral_axis
from ..data.dataset import dataset_view, open_dataset
from ..data.preprocess import preprocess_batch
from ..errors import CourseError
from ..files import atomic_save_npy, atomic_write_json
from ..progress import progress_bar
from .checkpoint import dataset_hash
from .models import feature_shape

FORMAT_VERSION = 2
VARIANTS = ("original", "flip", "dark", "flip_dark")
DARK_RANGE = (0.4, 0.9)    # the Augmenter's default darkening range
CACHE_ENV = "E2E_COURSE_CACHE"
STORE_DTYPE = np.float16   # halves the disk: 12-13 KB per frame and variant at 66x200


class FeatureCacheError(CourseError, ValueError):
    """An unknown variant, an unusable cache folder, or frames the cache does not cover."""


def default_cache_dir() -> Path:
    """``$E2E_COURSE_CACHE/features`` or ``~/.cache/e2e_course/features``."""
    root = os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "e2e_course"
    return Path(root) / "features"


def dark_factors(indices, dark_range=DARK_RANGE, seed: int = 0) -> np.ndarray:
    """Each frame's darkening factor, fixed by its index (the cache's stand-in for the
    Augmenter's per-epoch draw from the same range)."""
    lo, hi = dark_range
    u = np.random.default_rng(seed).random(int(np.max(indices, initial=-1)) + 1)
    return lo + (hi - lo) * u[np.asarray(indices, np.int64)]


def apply_variant(frames: np.ndarray, variant: str, axis: int, factors=None) -> np.ndarray:
    """(N, H, W, 3) frames as the augmentation ``variant`` sees them (``factors``: the
    per-frame darkening factors of the ``dark`` variants)."""
    if variant not in VARIANTS:
        raise FeatureCacheError(f"unknown feature variant {variant!r}; expected one of {VARIANTS}")
    out = []
    for k, f in enumerate(frames):
        if "flip" in variant:
            f, _ = flip(f, np.zeros(2, np.float32), axis)
        if "dark" in variant:
            f, _ = darken(f, controls=None, factor=float(factors[k]) if factors is not None else float(np.mean(DARK_RANGE)))
        out.append(f)
    return np.stack(out) if out else frames


def variant_labels(labels: np.ndarray, variant: str) -> np.ndarray:
    """Normalised (N, 2) labels for a variant: flipping negates steering."""
    labels = np.array(labels, np.float32, copy=True)
    if "flip" in variant:
        labels[:, 0] *= -1
    return labels


@dataclass(frozen=True)
class Backbone:
    """The frozen conv stack whose features are cached: the module, its weights' identity (file and
    sha256) and the backbone's name (``net``: ``vgg19``, ``efficientnet_lite0``)."""

    features: torch.nn.Module
    weights_identity: str
    net: str = "vgg19"


@dataclass(frozen=True)
class Variant:
    """One augmentation variant: its ``name`` (one of ``VARIANTS``), the image ``axis`` across the
    car (for the flips) and the darkening range its per-frame factors come from."""

    name: str
    axis: int
    dark_range: tuple = DARK_RANGE

    def __post_init__(self):
        if self.name not in VARIANTS:
            raise FeatureCacheError(f"unknown feature variant {self.name!r}; expected one of {VARIANTS}")


@dataclass(frozen=True)
class CacheSettings:
    """Where the cache lives and how a miss is computed: the folder (None: :func:`default_cache_dir`),
    the batch size and device of the backbone pass, the progress bar and the log."""

    cache_dir: str | os.PathLike | None = None
    batch_size: int = 32
    device: object = "cpu"
    progress: bool = True
    log: object = print


def cache_key(manifest_hash: str, n_frames: int, preprocess: dict, weights_identity: str, variant: Variant,
              indices=None, net: str = "vgg19") -> str:
    material = {"format": FORMAT_VERSION, "dataset": manifest_hash, "frames": int(n_frames),
                "preprocess": preprocess, "weights": weights_identity, "variant": variant.name,
                "axis": int(variant.axis), "dtype": np.dtype(STORE_DTYPE).name, "net": net,
                "dark_range": list(variant.dark_range) if "dark" in variant.name else None,
                "indices": None if indices is None else hashlib.sha256(np.asarray(indices, "<i8").tobytes()).hexdigest()}
    return hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()[:20]


@dataclass
class FeatureSet:
    """Cached features: ``arrays[variant]`` is (M, C, h, w) float16 (memory-mapped), one row
    per frame of ``index[variant]`` (sorted global frame indices; ``None`` = every frame)."""

    arrays: dict
    index: dict
    paths: dict
    hits: dict                       # variant -> True (read from disk) / False (computed)
    seconds: float = 0.0             # time spent computing (0 on a full hit)
    info: dict = field(default_factory=dict)

    @property
    def all_hit(self) -> bool:
        return all(self.hits.values())

    def rows(self, variant: str, frames) -> np.ndarray:
        """Row numbers in ``arrays[variant]`` of global frame indices ``frames``."""
        frames = np.asarray(frames, np.int64)
        index = self.index[variant]
        if index is None:
            return frames
        rows = np.searchsorted(index, frames)
        if len(frames) and (rows.max() >= len(index) or not np.array_equal(index[rows], frames)):
            raise FeatureCacheError(f"variant {variant!r} was computed for {len(index)} frames only; "
                                    "some requested frames are not among them")
        return rows

    def get(self, variant: str, frames) -> np.ndarray:
        return self.arrays[variant][self.rows(variant, frames)]

    def report(self) -> str:
        parts = [f"{v}: {'hit' if h else 'miss (computed)'}" for v, h in self.hits.items()]
        return "feature cache " + ", ".join(parts) + (f"; {self.seconds:.1f} s computing" if self.seconds else "")


@torch.inference_mode()
def compute_features(frames_fn, indices, features, config, variant: Variant, settings: CacheSettings = CacheSettings(),
                     name: str = "backbone") -> np.ndarray:
    """Run the frozen conv stack over ``frames_fn(indices[k:k+batch])`` for all ``indices``, each frame
    as ``variant`` sees it (a dark variant's factor fixed by the frame's index; mixed precision on
    CUDA: the features are stored as float16 anyway)."""

    indices = np.asarray(indices, np.int64)
    device, batch_size = torch.device(settings.device), settings.batch_size
    factors = dark_factors(indices, variant.dark_range) if "dark" in variant.name else None
    out = np.empty((len(indices), *feature_shape(features, config.output_shape)), STORE_DTYPE)
    features = features.to(device).eval()
    if device.type == "cpu":   # faster convs on CPU, same numbers (bench/train.py)
        features = features.to(memory_format=torch.channels_last)
    for start in progress_bar(range(0, len(indices), batch_size), desc=f"{name} features ({variant.name})",
                              disable=not settings.progress, unit="batch", leave=False):
        rows = slice(start, start + batch_size)
        part = None if factors is None else factors[rows]
        x = preprocess_batch(apply_variant(frames_fn(indices[rows]), variant.name, variant.axis, part), config)
        x = x.to(device, non_blocking=True)
        if device.type == "cpu":
            x = x.contiguous(memory_format=torch.channels_last)
        with torch.autocast("cuda", dtype=torch.float16, enabled=device.type == "cuda"):
            out[rows] = features(x).float().cpu().numpy().astype(STORE_DTYPE)
    return out


def cached_features(ds, backbone: Backbone, config, variants=("original", "flip"), augment_indices=None,
                    dark_range=DARK_RANGE, settings: CacheSettings = CacheSettings()) -> FeatureSet:
    """Features of dataset ``ds`` for each variant: read from the cache, or computed with the frozen
    ``backbone`` and saved (atomic, no pickle).

    ``original`` always covers every frame (training and validation read it); the augmented
    variants cover ``augment_indices`` (the training frames; default every frame), so
    validation frames are never pushed through the convs for augmentations nobody reads.
    """
    cache_dir = Path(settings.cache_dir) if settings.cache_dir is not None else default_cache_dir()
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FeatureCacheError(f"{cache_dir}: feature cache folder cannot be created ({exc.strerror or exc})") from None
    settings = replace(settings, cache_dir=cache_dir)
    subset = None if augment_indices is None else np.unique(np.asarray(augment_indices, np.int64))
    if subset is not None and len(subset) and (subset[0] < 0 or subset[-1] >= len(ds)):
        raise FeatureCacheError(f"augment_indices must lie in 0..{len(ds) - 1}")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise FeatureCacheError(f"unknown feature variant {unknown[0]!r}; expected one of {VARIANTS}")
    fs = FeatureSet({}, {}, {}, {}, 0.0, {"dataset_hash": dataset_hash(ds.manifest),
                                          "weights": backbone.weights_identity})
    for variant in variants:
        idx = None if variant == "original" else subset
        t0 = time.perf_counter()
        found = [_variant(part, backbone, config, Variant(variant, lateral_axis(dataset_view(part.manifest)),
                                                          dark_range), local, settings)
                 for part, local in _parts(ds, idx)]
        hit = all(f[2] for f in found)
        fs.seconds += 0.0 if hit else time.perf_counter() - t0
        arr = found[0][0] if len(found) == 1 else np.concatenate([f[0] for f in found])
        fs.arrays[variant], fs.index[variant], fs.paths[variant], fs.hits[variant] = arr, idx, found[0][1], hit
    if settings.log:
        settings.log(fs.report())
    return fs


def _parts(ds, idx):
    """(dataset of one folder, its local frame subset) for each folder of ``ds``: each folder's
    features are cached on their own, so a dataset that grows by a folder computes only the new one."""
    if len(ds.roots) == 1:
        return [(ds, idx)]
    out, start = [], 0
    for root in ds.roots:
        part = open_dataset(root)
        local = None if idx is None else idx[(idx >= start) & (idx < start + len(part))] - start
        out.append((part, local))
        start += len(part)
    return out


def _variant(ds, backbone: Backbone, config, variant: Variant, idx, settings: CacheSettings):
    """(array, path, hit) of one variant of one folder: read from the cache or computed and written."""
    mhash, pre, net = dataset_hash(ds.manifest), config.to_dict(), backbone.net
    frames = np.arange(len(ds)) if idx is None else idx
    key = cache_key(mhash, len(ds), pre, backbone.weights_identity, variant, idx, net)
    path = Path(settings.cache_dir) / f"{net}-{variant.name}-{key}.npy"
    arr = _read(path, (len(frames), *feature_shape(backbone.features, config.output_shape)), settings.log)
    if arr is not None:
        return arr, path, True
    t0 = time.perf_counter()
    data = compute_features(ds.frames_at, frames, backbone.features, config, variant, settings, net)
    atomic_save_npy(path, data)
    atomic_write_json(path.with_suffix(".json"), {
        "dataset_root": str(ds.root), "dataset_hash": mhash, "frames": len(ds), "variant": variant.name, "net": net,
        "rows": len(frames), "subset": idx is not None, "preprocess": pre, "weights": backbone.weights_identity,
        "dark_range": list(variant.dark_range), "shape": list(data.shape), "dtype": np.dtype(STORE_DTYPE).name,
        "seconds": time.perf_counter() - t0})
    return np.load(path, mmap_mode="r", allow_pickle=False), path, False


def _read(path: Path, expected: tuple, log) -> np.ndarray | None:
    if not path.is_file():
        return None
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        if log:
            log(f"feature cache {path.name}: unreadable ({exc}); recomputing")
        return None
    if arr.shape != expected or arr.dtype != STORE_DTYPE:
        if log:
            log(f"feature cache {path.name}: shape {arr.shape} {arr.dtype}, expected {expected}; recomputing")
        return None
    return arr
