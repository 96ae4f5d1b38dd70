"""Splits and the torch input pipeline (notebook 02; training uses it in notebook 03).

:func:`split_by_episode` keeps every episode on one side (neighbouring frames are
near-duplicates, so a frame-level split, :func:`split_by_frame`, leaks). :class:`FrameDataset`
reads frames from the memory-mapped shards, augments on the fly, then calls the same
:func:`~e2e_course.data.preprocess.preprocess` the driver calls. Targets are normalised
``[steering / 100, throttle / 60]``.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from ..controls import STEERING_MAX, THROTTLE_MAX
from ..errors import CourseError
from .dataset import DrivingDataset, open_dataset
from .preprocess import PreprocessConfig, config_for_dataset, preprocess

PAPER_RATIO = (70_000, 15_000)


class DataError(CourseError, ValueError):
    """Data that cannot be trained on: empty splits, bad frames or labels, bad indices."""


class Split(NamedTuple):
    train: np.ndarray     # global frame indices
    val: np.ndarray


def _fraction(val_fraction, ratio) -> float:
    if val_fraction is None:
        if len(ratio) != 2 or min(ratio) < 0 or sum(ratio) <= 0:
            raise DataError(f"ratio must be (train, val) counts >= 0, got {ratio}")
        val_fraction = ratio[1] / (ratio[0] + ratio[1])
    if not 0.0 < val_fraction < 1.0:
        raise DataError(f"val_fraction={val_fraction:g} leaves one side of the split empty; use a value in (0, 1)")
    return float(val_fraction)


def _episodes_of(ds) -> np.ndarray:
    return np.asarray(ds.episodes if hasattr(ds, "episodes") else ds)


def split_by_episode(ds, val_fraction: float | None = None, ratio=PAPER_RATIO, seed: int = 0,
                     indices=None) -> Split:
    """Whole episodes go to validation (in a seeded random order) until it holds about
    ``val_fraction`` of the frames (default: the paper's 15,000 of 85,000). ``ds`` is a
    dataset or its per-frame episode array; ``indices`` restricts the split to a subset."""
    frac = _fraction(val_fraction, ratio)
    episodes = _episodes_of(ds)
    idx = np.arange(len(episodes)) if indices is None else np.asarray(indices, np.int64)
    ep = episodes[idx]
    names, sizes = np.unique(ep, return_counts=True)
    if len(names) < 2:
        raise DataError(f"an episode-level split needs at least 2 episodes, the data has {len(names)} "
                        f"({names.tolist()}); record more episodes")
    order = np.random.default_rng(seed).permutation(len(names))
    cum = np.cumsum(sizes[order])
    k = int(np.clip(np.argmin(np.abs(cum - frac * len(idx))) + 1, 1, len(names) - 1))
    val_eps = names[order[:k]]
    in_val = np.isin(ep, val_eps)
    return Split(idx[~in_val], idx[in_val])


def split_by_frame(ds, val_fraction: float | None = None, ratio=PAPER_RATIO, seed: int = 0, indices=None) -> Split:
    """Random frames to validation: LEAKS near-duplicate neighbours (the pitfall in notebook 02)."""
    frac = _fraction(val_fraction, ratio)
    n = len(_episodes_of(ds)) if indices is None else len(indices)
    idx = np.arange(n) if indices is None else np.asarray(indices, np.int64)
    perm = np.random.default_rng(seed).permutation(idx)
    k = int(round(frac * len(idx)))
    if k == 0 or k == len(idx):
        raise DataError(f"val_fraction={frac:g} of {len(idx)} frames leaves one side of the split empty")
    return Split(np.sort(perm[k:]), np.sort(perm[:k]))


def _where(ds, i: int) -> str:
    try:
        shard, j = ds.locate(int(i))
        return f"{Path(shard.root) / 'shards' / shard.name}.*.npy index {j} (frame {i})"
    except (AttributeError, IndexError):
        return f"frame {i}"


def check_labels(ds, indices) -> None:
    """Raise :class:`DataError` naming shard and index of the first NaN or out-of-range label."""
    c = ds.controls[indices]
    bad = ~np.isfinite(c).all(1) | (np.abs(c[:, 0]) > STEERING_MAX) | (np.abs(c[:, 1]) > THROTTLE_MAX)
    if bad.any():
        i = int(np.asarray(indices)[np.flatnonzero(bad)[0]])
        raise DataError(f"{_where(ds, i)}: label {ds.controls[i].tolist()} is NaN or out of range "
                        "(steering -100..100, throttle -60..60)")


class FrameDataset(Dataset):
    """``(x, y)``: x float32 (3, 66, 200) from :func:`preprocess`, y float32 (2,) normalised.

    ``data`` is an opened dataset or its folder; ``indices`` the frames to use (with repeats,
    e.g. from :func:`~e2e_course.data.balance.balance`); ``augment`` an
    :class:`~e2e_course.data.augment.Augmenter` (or any picklable ``f(frame, controls, rng)``).
    Pickles without its memory maps, so spawned workers reopen the folder.
    """

    def __init__(self, data, indices=None, config: PreprocessConfig | None = None, augment=None, seed: int = 0):
        ds = data if isinstance(data, DrivingDataset) else open_dataset(data)
        self.root, self.roots = Path(ds.root), list(ds.roots)
        self._ds = ds
        self.indices = np.arange(len(ds)) if indices is None else np.asarray(indices, np.int64).ravel()
        if len(self.indices) == 0:
            raise DataError(f"{self.root}: no frames to train on (the split or the balancing left none; "
                            "check val_fraction / drop_straight, or record more data)")
        bad = (self.indices < 0) | (self.indices >= len(ds))
        if bad.any():
            raise DataError(f"{self.root}: index {int(self.indices[bad][0])} outside the dataset of {len(ds)} frames")
        check_labels(ds, self.indices)
        self.config = config or config_for_dataset(ds)
        self.config.crop_box(ds.frame_shape)          # a crop outside the frame fails here, not in a worker
        self.augment = augment
        self.seed = seed

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_ds"] = None
        return state

    @property
    def ds(self) -> DrivingDataset:
        if self._ds is None:
            self._ds = open_dataset(self.roots)
        return self._ds

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, k: int):
        i = int(self.indices[k])
        ds = self.ds
        frame = ds.frame(i)
        if frame.dtype != np.uint8 or frame.shape != tuple(ds.frame_shape):
            raise DataError(f"{_where(ds, i)}: frame {frame.dtype} {frame.shape}, expected uint8 {tuple(ds.frame_shape)}")
        controls = ds.controls[i]
        if self.augment is not None:     # one stream per item: the same draws in any worker or process
            frame, controls = self.augment(frame, controls, np.random.default_rng([self.seed, k]))
        y = torch.tensor([controls[0] / STEERING_MAX, controls[1] / THROTTLE_MAX], dtype=torch.float32)
        return preprocess(frame, self.config), y


def collate(samples):
    """Stack ``(x, y)`` samples with numpy: torch.stack's threads stall on a busy 2-core CPU."""
    x = np.stack([x.numpy() for x, _ in samples])
    y = np.stack([y.numpy() for _, y in samples])
    return torch.from_numpy(x), torch.from_numpy(y)


class RankBatches:
    """The batches of one process of a distributed run: every process draws the same global
    batches (same seed), and process ``rank`` of ``world`` takes items ``rank, rank + world, ...``
    of each, so together they see exactly what one process would."""

    def __init__(self, n: int, batch_size: int, shuffle: bool, seed: int, rank: int, world: int):
        self.n, self.batch_size, self.shuffle, self.seed, self.rank, self.world = n, batch_size, shuffle, seed, rank, world

    def __iter__(self):
        order = torch.randperm(self.n, generator=torch.Generator().manual_seed(self.seed)).tolist() \
            if self.shuffle else list(range(self.n))
        for s in range(0, self.n, self.batch_size):
            batch = order[s:s + self.batch_size]
            if len(batch) >= self.world:        # every process gets a share, so all take the same steps
                yield batch[self.rank::self.world]

    def __len__(self) -> int:
        return math.ceil(self.n / self.batch_size)


CUDA_WORKERS = 4      # reader processes per GPU when the loader feeds CUDA (at most one per CPU core)


@dataclass(frozen=True)
class LoaderSettings:
    """How a loader reads and which share of each batch it takes: ``num_workers`` reader processes
    (0: the main process), ``pin_memory`` (page-locked batches, for fast copies to a GPU),
    ``persistent_workers`` (kept alive between epochs), and this process's ``rank`` of ``world``
    in a distributed run (:class:`RankBatches`)."""

    num_workers: int = 0
    pin_memory: bool = False
    persistent_workers: bool = False
    rank: int = 0
    world: int = 1

    @classmethod
    def for_device(cls, device, num_workers: int | None = None, rank: int = 0, world: int = 1) -> "LoaderSettings":
        """The settings training uses on ``device``: on CUDA, pinned memory and (``num_workers=None``)
        ``CUDA_WORKERS`` reader processes, at most one per core; elsewhere the main process reads
        unless ``num_workers`` asks for workers."""
        cuda = torch.device(device).type == "cuda"
        if num_workers is None:
            num_workers = min(CUDA_WORKERS, os.cpu_count() or 1) if cuda else 0
        return cls(num_workers=num_workers, pin_memory=cuda, rank=rank, world=world)


def make_loader(data, indices=None, config: PreprocessConfig | None = None, augment=None, batch_size: int = 128,
                shuffle: bool = True, seed: int = 0, settings: LoaderSettings = LoaderSettings()) -> DataLoader:
    """A DataLoader over a :class:`FrameDataset` (built from ``data`` unless it is one).

    Workers (``settings.num_workers``) use the ``spawn`` start method, which works the same in
    notebooks, on Linux and on Windows; 0 (default) reads in the main process, best for small data.
    """
    fd = data if isinstance(data, FrameDataset) else FrameDataset(data, indices, config, augment, seed)
    cores, workers = os.cpu_count() or 1, settings.num_workers
    if workers < 0 or workers > cores * 4:
        raise DataError(f"num_workers={workers} (--workers): expected 0 .. {cores * 4} ({cores} CPU cores)")
    kw = {}
    if workers > 0:
        kw = {"multiprocessing_context": "spawn", "persistent_workers": settings.persistent_workers}
    batches = RankBatches(len(fd), batch_size, shuffle, seed, settings.rank, settings.world)
    return DataLoader(fd, batch_sampler=batches, num_workers=workers, pin_memory=settings.pin_memory,
                      collate_fn=collate, **kw)
