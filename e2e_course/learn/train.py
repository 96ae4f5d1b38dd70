"""Training the paper's way: MSE, Adam, batch 128, up to 20 epochs, early stopping (notebook 03;
``e2e-course train``; the pipeline).

The steps, each a function a lesson can show:

1. :class:`TrainConfig` holds every setting (its ``to_dict()`` is what history and checkpoints record);
2. :func:`prepare_indices`: the episode-level split, then balancing of the training side;
3. :func:`build_model_for`: the network (and, for transfer models, the frozen backbone's weights);
4. :func:`frame_inputs` / :func:`feature_inputs`: batches of pre-processed frames, or of cached
   frozen-backbone features (transfer models train only their head), from the :class:`Frames`
   of the run, in the :class:`Session` (device, processes, cache, log) it runs in;
5. :func:`fit_epoch`: one pass of loss, backward and optimiser step;
6. :func:`evaluate_loss`: validation MSE and RMSE in the paper's units;
7. :func:`save_epoch`: ``best.pt`` (lowest validation loss) and ``last.pt`` (model + optimiser +
   state, for ``resume=True``), ``history.json`` and ``history.csv``;
8. :func:`train`: the loop over epochs with early stopping, resumable with the same settings.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..controls import STEERING_MAX, THROTTLE_MAX
from ..data.augment import Augmenter
from ..data.balance import BalanceConfig, balance
from ..data.dataset import DrivingDataset, dataset_view, open_dataset, read_manifest
from ..data.loader import FrameDataset, LoaderSettings, make_loader, split_by_episode
from ..data.preprocess import PreprocessConfig, config_for_dataset
from ..errors import CourseError
from ..files import atomic_write_bytes, atomic_write_json, shown
from ..presets import get_preset
from ..progress import progress_bar
from .backbones import MEAN_RGB, STD_RGB
from .checkpoint import (
    CheckpointError,
    CorruptCheckpoint,
    check_compatible,
    dataset_hash,
    load_checkpoint,
    load_trained_state,
    make_meta,
    save_checkpoint,
)
from .device import pick_device
from .distributed import Context, all_finite, barrier, context, reduction_device, start, stop, sum_all, wrap
from .features import Backbone, CacheSettings, cached_features, variant_labels
from .models import DISPLAY_NAMES, build_model, count_parameters, is_transfer, model_kind
from .weights import load_backbone_weights

# The colour pipeline per model (notebook 03 explains the choice for the transfer models).
DEFAULT_COLOUR = {"pilotnet": "yuv", "vgg19": "rgb_imagenet", "efficientnet_lite0": "rgb"}
# Settings a resumed run may change; any other TrainConfig field must be what the run started with.
RESUMABLE_CHANGES = ("epochs", "patience", "device", "num_workers", "weights")
# Settings a call may differ in and still be given a finished run (``train_one``); its epochs must
# match, and ``init`` counts only as warm start or not, since run folders may move.
FINISHED_RUN_CHANGES = ("patience", "device", "num_workers", "weights", "allow_random_init")
HISTORY_FIELDS = ("epoch", "train_loss", "val_loss", "val_rmse_steering", "val_rmse_throttle",
                  "train_seconds", "val_seconds", "images_per_s", "wall_seconds")


class TrainError(CourseError, RuntimeError):
    """A run that cannot start or go on (run folder in use, nothing to resume, ...)."""


class NonFiniteLoss(TrainError):
    """The loss became NaN or infinite: the run stops, the last good checkpoint is kept."""


# -- 1. the settings --------------------------------------------------------------------------
@dataclass(frozen=True)
class TrainConfig:
    """Every setting of a training run. :meth:`from_preset` fills sizes from a preset."""

    model: str = "pilotnet"
    epochs: int = 8
    batch_size: int = 128
    lr: float = 1e-3
    patience: int = 3
    seed: int = 0
    train_frames: int | None = None       # cap on each side of the split (random frames within it)
    val_frames: int | None = None
    val_fraction: float | None = None     # None: train_frames : val_frames
    split_folders: int | None = None      # only the first N folders are split and capped; later ones all train
    colour: str | None = None             # None: the model's own (DEFAULT_COLOUR)
    model_config: dict = field(default_factory=dict)
    balance: BalanceConfig | None = BalanceConfig()
    augment: Augmenter | None = None      # None: flip and darken along the dataset view's axis
    feature_cache: bool = True            # transfer models: train the head on cached features
    variants: tuple = ("original", "flip", "dark", "flip_dark")   # the Augmenter's flip and darken
    weights: str | None = None            # a backbone weights file (default: torchvision's cache / the package)
    init: str | None = None               # warm start: a checkpoint of the same model whose trained weights
                                          # start the run (Fig. 9's rounds, notebook 04); None: fresh weights
    allow_random_init: bool = False
    num_workers: int | None = None        # None: reader processes and pinned memory on CUDA, none elsewhere
    device: str | None = None             # None or "auto": CUDA, then Apple's mps, then CPU
    preset: str = "laptop"

    @classmethod
    def from_preset(cls, preset=None, **overrides) -> "TrainConfig":
        """Sizes from the preset (an override of None keeps the preset's size), the rest as given."""
        p = get_preset(preset)
        sizes = dict(epochs=p.epochs, batch_size=p.batch_size, patience=p.patience, train_frames=p.train_frames,
                     val_frames=p.val_frames)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise TrainError(f"unknown training setting(s) {unknown}; expected some of {sorted(known)}")
        given = {k: v for k, v in overrides.items() if not (k in sizes and v is None)}
        return cls(**{**sizes, "preset": p.name, **given})

    def to_dict(self) -> dict:
        d = asdict(self)
        d["variants"] = list(self.variants)
        d["device"] = None if self.device is None else str(self.device)
        d["init"] = None if self.init is None else str(self.init)
        return d


# -- 2. the frames both models share ----------------------------------------------------------------
def _subset(idx: np.ndarray, n: int | None, seed: int) -> np.ndarray:
    if n is None or len(idx) <= n:
        return idx
    return np.sort(np.random.default_rng(seed).choice(idx, size=n, replace=False))


def split_indices(ds, config: TrainConfig) -> tuple[np.ndarray, np.ndarray]:
    """(training pool before balancing, val indices): episode-level split at the train:val ratio,
    each side capped at the frame counts (random frames within the side). With ``split_folders=N``
    only the first N folders are split and capped; every frame of a later folder trains (the data a
    round of notebook 04's iterations adds), so every round validates on the same frames."""
    ratio = (config.train_frames or 70_000, config.val_frames or 15_000)
    pool, added = None, np.zeros(0, np.int64)
    if config.split_folders is not None:
        folder = ds.folder_of_frames()
        pool, added = np.flatnonzero(folder < config.split_folders), np.flatnonzero(folder >= config.split_folders)
    split = split_by_episode(ds, val_fraction=config.val_fraction, ratio=ratio, seed=config.seed, indices=pool)
    return (np.union1d(_subset(split.train, config.train_frames, config.seed), added),
            _subset(split.val, config.val_frames, config.seed + 1))


def prepare_indices(ds, config: TrainConfig):
    """(train indices after balancing, val indices, balance report): the frames every model shares.
    :func:`split_indices`, then balancing on the training side only."""
    pool, val_idx = split_indices(ds, config)
    train_idx, report = balanced(ds, pool, config)
    return train_idx, val_idx, report


def balanced(ds, pool: np.ndarray, config: TrainConfig):
    """(balanced training indices, balance report or None without ``config.balance``)."""
    if config.balance is None:
        return pool, None
    return balance(ds.controls, ds.strategies, config.balance, seed=config.seed, indices=pool)


# -- 3. the network ------------------------------------------------------------------------------------
def build_model_for(config: TrainConfig, log=print):
    """(model, weights info or None): the network, with ImageNet weights in a transfer model's backbone."""
    torch.manual_seed(config.seed)
    model = build_model(config.model, **config.model_config)
    weights_info = None
    if is_transfer(model):
        weights_info = load_backbone_weights(model, config.weights, allow_random_init=config.allow_random_init,
                                             seed=config.seed)
        if not weights_info.pretrained and log:
            log(f"WARNING: {DISPLAY_NAMES[config.model]} conv layers are RANDOM FILTERS (no ImageNet weights; "
                "allow_random_init=True). This run tests the code path, not transfer learning.")
    return model, weights_info


def preprocess_for(kind: str, ds, colour: str | None = None):
    """The pre-processing a model gets: the view's crop, then its colour pipeline (YUV for PilotNet,
    what the ImageNet filters were trained on for a transfer model)."""
    pre = config_for_dataset(ds, colour=colour or DEFAULT_COLOUR.get(kind, "yuv"))
    if kind == "efficientnet_lite0" and colour is None:
        pre = replace(pre, mean=MEAN_RGB, std=STD_RGB)
    return pre


def augmentations(aug: Augmenter, cached: bool) -> dict:
    """What a model saw, as the report and the checkpoint record it."""
    return {"flip": aug.p_flip, "dark": aug.p_darken, "dark_range": list(aug.darken_range), "shift": aug.p_shift,
            "shadow": aug.p_shadow, "how": "cached feature variants" if cached else "on the fly"}


# -- 4. batches ------------------------------------------------------------------------------------------
@dataclass
class Inputs:
    """What the loop feeds: ``forward(x)`` on batches from ``epoch(e)`` (training) and ``val()``."""

    forward: object
    epoch: object
    val: object
    n_batches: int
    feature_seconds: float = 0.0
    cache_report: str | None = None


@dataclass(frozen=True)
class Frames:
    """The frames a run learns from: the dataset, its training and validation indices, the
    pre-processing the model gets and the augmentation of the training frames."""

    ds: object
    train_idx: np.ndarray
    val_idx: np.ndarray
    pre: PreprocessConfig
    augmenter: Augmenter
    pool: np.ndarray | None = None     # the training side before balancing (None: train_idx)


@dataclass(frozen=True)
class Session:
    """Where this process trains: its device, its place in a distributed run, the feature cache
    folder (None: the default), the progress bar and the log (None: silent)."""

    device: torch.device = torch.device("cpu")
    ctx: Context = Context()
    cache_dir: object = None
    progress: bool = False
    log: object = None


def frame_inputs(model, frames: Frames, config: TrainConfig, session: Session = Session()) -> Inputs:
    """Batches of pre-processed (and, for training, augmented) frames: the whole network trains."""
    device, ctx = session.device, session.ctx
    reading = LoaderSettings.for_device(device, config.num_workers, rank=ctx.rank, world=ctx.world)

    def epoch(e):
        fd = FrameDataset(frames.ds, frames.train_idx, frames.pre, frames.augmenter, seed=config.seed * 1000 + e)
        for x, y in make_loader(fd, batch_size=config.batch_size, shuffle=True, seed=config.seed * 1000 + e,
                                settings=reading):
            yield x.to(device, non_blocking=True), y.to(device, non_blocking=True)

    val_loader = make_loader(FrameDataset(frames.ds, frames.val_idx, frames.pre), batch_size=config.batch_size,
                             shuffle=False, settings=replace(reading, persistent_workers=reading.num_workers > 0))
    return Inputs(model, epoch, lambda: ((x.to(device), y.to(device)) for x, y in val_loader),
                  math.ceil(len(frames.train_idx) / config.batch_size))


class FeatureBatches:
    """Batches of cached backbone features: each frame's variant drawn per epoch like the Augmenter."""

    def __init__(self, fs, labels: np.ndarray, indices, variants_p: dict, batch_size: int, seed: int, device,
                 ctx=Context()):
        self.labels, self.indices, self.ctx = labels, np.asarray(indices), ctx
        self.names = list(variants_p)
        p = np.asarray([variants_p[v] for v in self.names], np.float64)
        self.p = p / p.sum()
        self.batch_size, self.seed, self.device = batch_size, seed, device
        self.arrays = {v: np.asarray(fs.arrays[v]) for v in self.names}   # into RAM (1 GB/variant at paper scale)
        self.rows = {v: fs.rows(v, self.indices) for v in self.names}       # frame k -> its row per variant

    def epoch(self, epoch: int, shuffle: bool = True):
        rng = np.random.default_rng([self.seed, epoch])
        order = rng.permutation(len(self.indices)) if shuffle else np.arange(len(self.indices))
        choice = rng.choice(len(self.names), size=len(order), p=self.p) if shuffle else np.zeros(len(order), int)
        for s in range(0, len(order), self.batch_size):
            k, var = order[s:s + self.batch_size], choice[s:s + self.batch_size]
            if len(k) < self.ctx.world:
                continue
            k, var = k[self.ctx.rank::self.ctx.world], var[self.ctx.rank::self.ctx.world]   # this process's share
            x = np.empty((len(k), *self.arrays[self.names[0]].shape[1:]), np.float32)
            y = self.labels[self.indices[k]].copy()
            for j, name in enumerate(self.names):
                m = var == j
                if m.any():
                    x[m] = self.arrays[name][self.rows[name][k[m]]]
                    y[m] = variant_labels(y[m], name)
            yield torch.from_numpy(x).to(self.device), torch.from_numpy(y).to(self.device)

    def __len__(self):
        return math.ceil(len(self.indices) / self.batch_size)


def variant_probabilities(variants, aug: Augmenter) -> dict:
    """How often each cached variant stands in for a frame: the Augmenter's flip/darken odds."""
    pf = aug.p_flip if "flip" in variants else 0.0
    pd = aug.p_darken if "dark" in variants else 0.0
    p = {"original": (1 - pf) * (1 - pd), "flip": pf * (1 - pd), "dark": (1 - pf) * pd, "flip_dark": pf * pd}
    return {v: p[v] for v in variants if p[v] > 0}


def augment_pool(frames: Frames) -> np.ndarray:
    """The frames whose augmented features are cached: the training side before balancing, so
    a round that adds a folder and so rebalances every folder still finds the old folders' features."""
    return frames.train_idx if frames.pool is None else frames.pool


def feature_inputs(model, frames: Frames, config: TrainConfig, weights_info, session: Session = Session()) -> Inputs:
    """Batches of cached frozen-backbone features: only the head trains (notebook 03, section 6)."""
    aug, ctx, device = frames.augmenter, session.ctx, session.device
    if aug.p_shift > 0 or aug.p_shadow > 0:
        raise TrainError("cached features cover flip and darkening only; set feature_cache=False to train a "
                         "transfer model with shift or shadow augmentation")
    if not ctx.main:
        barrier(ctx)                   # rank 0 computes and writes the cache; the others then read it
    fs = cached_features(frames.ds, Backbone(model.features, weights_info.identity, net=config.model), frames.pre,
                         variants=config.variants, augment_indices=augment_pool(frames), dark_range=aug.darken_range,
                         settings=CacheSettings(session.cache_dir, device=device, progress=session.progress,
                                                log=session.log))
    if ctx.main:
        barrier(ctx)
    labels = (frames.ds.controls / np.array([STEERING_MAX, THROTTLE_MAX], np.float32)).astype(np.float32)
    train_b = FeatureBatches(fs, labels, frames.train_idx, variant_probabilities(config.variants, aug),
                             config.batch_size, config.seed, device, ctx)
    val_b = FeatureBatches(fs, labels, frames.val_idx, {"original": 1.0}, config.batch_size, config.seed, device, ctx)
    return Inputs(model.head, train_b.epoch, lambda: val_b.epoch(0, shuffle=False), len(train_b),
                  fs.seconds, fs.report())


# -- 5. and 6. one epoch, and the validation loss -------------------------------------------------
def fit_epoch(forward, batches, optimizer, ctx=Context()) -> tuple[float, int]:
    """One pass over the training batches: MSE loss, backward, optimiser step.
    Returns (mean loss, frames seen); raises :class:`NonFiniteLoss` at the first NaN/inf loss."""
    total, count = 0.0, 0
    for b, (x, y) in enumerate(batches):
        loss = F.mse_loss(forward(x), y)
        if not all_finite(loss, ctx):
            raise NonFiniteLoss(f"loss became {loss.item()} at batch {b} (try a lower learning rate)")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        total, count = total + loss.item() * len(y), count + len(y)
    return total / max(count, 1), count


@torch.no_grad()
def evaluate_loss(forward, batches, ctx=Context(), device="cpu") -> tuple[float, float, float]:
    """(MSE normalised, steering RMSE, throttle RMSE in paper units) over all batches (of all processes;
    ``device``: the training device, where a GPU run's process group sums the errors)."""
    se, n = torch.zeros(2, dtype=torch.float64), 0
    for x, y in batches:
        se += ((forward(x).float() - y) ** 2).sum(0).double().cpu()
        n += len(y)
    *sums, n = sum_all([*se.tolist(), n], ctx, reduction_device(ctx, device))
    mse = torch.tensor(sums, dtype=torch.float64) / max(n, 1)
    return float(mse.mean()), float(mse[0].sqrt()) * STEERING_MAX, float(mse[1].sqrt()) * THROTTLE_MAX


# -- 7. what an epoch leaves on disk -----------------------------------------------------------------
@dataclass
class TrainState:
    """Where a run stands: restored from ``last.pt`` on resume."""

    history: list = field(default_factory=list)
    best_val: float = math.inf
    best_epoch: int | None = None
    bad_epochs: int = 0
    start_epoch: int = 1
    wall_seconds: float = 0.0        # earlier sessions of a resumed run
    stopped: str | None = None       # early_stopping once it stopped early

    def update(self, row: dict) -> bool:
        """Add an epoch's row; True if it is the best so far."""
        self.history.append(row)
        improved = row["val_loss"] < self.best_val
        if improved:
            self.best_val, self.best_epoch, self.bad_epochs = row["val_loss"], row["epoch"], 0
        else:
            self.bad_epochs += 1
        return improved

    def to_dict(self, optimizer=None) -> dict:
        """What a checkpoint keeps to go on from here (``last.pt`` also the optimiser's state)."""
        out = {"history": self.history, "best_val": self.best_val, "best_epoch": self.best_epoch,
               "bad_epochs": self.bad_epochs, "wall_seconds": self.wall_seconds, "stopped": self.stopped}
        return out if optimizer is None else {"optimizer": optimizer.state_dict(), **out}


def settings_differ(saved: dict, now: dict, may_differ: tuple = RESUMABLE_CHANGES) -> str | None:
    """The first TrainConfig field (outside ``may_differ``) whose value differs, or None."""
    plain = lambda d: json.loads(json.dumps(d, sort_keys=True, default=str))     # noqa: E731  tuples -> lists
    saved, now = plain(saved), plain(now)
    return next((k for k in sorted(set(saved) | set(now)) if k not in may_differ and saved.get(k) != now.get(k)),
                None)


def _load_for_resume(last_path: Path) -> dict:
    """``last.pt`` read for a resume; a damaged one says how to go on from ``best.pt`` instead."""
    try:
        return load_checkpoint(last_path)
    except CorruptCheckpoint as exc:
        best = last_path.with_name("best.pt")
        how = (f"to resume from the best epoch instead, copy {best} over it and run again with --resume"
               if best.is_file() else "no best.pt to resume from: start again in another --out")
        raise CorruptCheckpoint(f"{exc}; {how}") from None


def warm_start(model, checkpoint, preprocess: dict, weights, log=print) -> None:
    """Start ``model`` from the trained weights of ``checkpoint`` (the same kind, pre-processing and
    backbone weights; any dataset): the previous round's model in Fig. 9's rounds (notebook 04)."""
    ckpt = load_checkpoint(checkpoint)
    check_compatible(ckpt["meta"], checkpoint, model_kind=model_kind(model), preprocess=preprocess)
    if ckpt["meta"].get("weights") != weights:
        raise CheckpointError(f"{checkpoint}: trained with backbone weights {ckpt['meta'].get('weights')}, "
                              f"this run has {weights}")
    load_trained_state(model, ckpt["state_dict"], checkpoint)
    if log:
        log(f"warm start from {shown(checkpoint)} (epoch {ckpt['meta'].get('epoch')})")


def resume_state(last_path: Path, model, optimizer, meta_expected: dict, log=print) -> TrainState:
    """Model and optimiser from ``last.pt`` (checked against this run's settings) and the run's state."""
    ckpt = _load_for_resume(last_path)
    check_compatible(ckpt["meta"], last_path, model_kind=meta_expected["model_kind"],
                     preprocess=meta_expected["preprocess"], dataset_hash=meta_expected["dataset_hash"])
    if ckpt["meta"].get("weights") != meta_expected["weights"]:
        raise CheckpointError(f"{last_path}: trained with weights {ckpt['meta'].get('weights')}, "
                              f"this run has {meta_expected['weights']}")
    saved_cfg, now_cfg = ckpt["meta"].get("train_config") or {}, meta_expected["train_config"]
    differs = settings_differ(saved_cfg, now_cfg)
    if differs is not None:
        raise CheckpointError(f"{last_path}: the run started with {differs}={saved_cfg.get(differs)!r}, this one has "
                              f"{differs}={now_cfg.get(differs)!r}; resume with the run's settings, or train into "
                              "another --out")
    raw = ckpt.get("train_state")
    if not isinstance(raw, dict) or "history" not in raw:
        raise CheckpointError(f"{last_path}: no train_state (history, optimizer) to resume from")
    load_trained_state(model, ckpt["state_dict"], last_path)
    if "optimizer" not in raw and log:      # a best.pt copied over last.pt: Adam starts afresh from there
        log(f"{shown(last_path)}: no optimizer state (a copy of best.pt?); Adam's moments start afresh")
    try:
        if "optimizer" in raw:
            optimizer.load_state_dict(raw["optimizer"])
    except (RuntimeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{last_path}: cannot resume ({str(exc).splitlines()[0]})") from None
    state = TrainState(list(raw["history"]), float(raw["best_val"]), raw["best_epoch"], int(raw["bad_epochs"]),
                       int(ckpt["meta"]["epoch"]) + 1, float(raw.get("wall_seconds", 0.0)), raw.get("stopped"))
    if log:
        log(f"resuming {shown(last_path.parent)} after epoch {state.start_epoch - 1} "
            f"(best val {state.best_val:.4f} at epoch {state.best_epoch})")
    return state


def write_history(run_dir: Path, history: list, info: dict) -> None:
    atomic_write_json(run_dir / "history.json", {"info": info, "epochs": history})
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=HISTORY_FIELDS, extrasaction="ignore")
    w.writeheader()
    w.writerows(history)
    atomic_write_bytes(run_dir / "history.csv", lambda f: f.write(buf.getvalue().encode()))


RUN_FILES = ("best.pt", "last.pt", "history.json", "history.csv")


def clear_stale_temps(run_dir: Path) -> list:
    """Remove the temp files a run killed mid-write left (``.last.pt.*.tmp``, ...); returns them."""
    stale = [t for name in RUN_FILES for t in run_dir.glob(f".{name}.*.tmp")]
    for t in stale:
        t.unlink(missing_ok=True)
    return stale


def save_epoch(run_dir: Path, model, meta: dict, state: TrainState, optimizer, improved: bool, info: dict) -> None:
    """``best.pt`` when the epoch improved, always ``last.pt`` and the history. ``best.pt`` keeps the
    run's state but not the optimiser's (it stays small), so a run can go on from its best epoch
    when ``last.pt`` is damaged."""
    if improved:
        save_checkpoint(run_dir / "best.pt", model, meta, train_state=state.to_dict())
    save_checkpoint(run_dir / "last.pt", model, meta, train_state=state.to_dict(optimizer))
    write_history(run_dir, state.history, info)


# -- 8. the whole run --------------------------------------------------------------------------------
@dataclass
class TrainResult:
    run_dir: Path
    model_kind: str
    best_checkpoint: Path | None
    last_checkpoint: Path | None
    history: list
    best_epoch: int | None
    best_val_loss: float
    stopped: str                 # completed | early_stopping | non_finite_loss
    trainable_params: int
    frozen_params: int
    wall_seconds: float          # all epochs, this and earlier (resumed) sessions
    feature_seconds: float = 0.0  # transfer models: computing the frozen features (0 on a cache hit)
    info: dict = field(default_factory=dict)

    @property
    def best_rmse(self) -> tuple[float, float]:
        """(steering, throttle) validation RMSE in paper units at the best epoch."""
        row = next((h for h in self.history if h["epoch"] == self.best_epoch), None)
        return (row["val_rmse_steering"], row["val_rmse_throttle"]) if row else (math.nan, math.nan)


@dataclass
class RunFiles:
    """What a run writes and where: its folder, the pre-processing and dataset hash every checkpoint
    records, the metadata shared by every epoch (``common``), the history's ``info``, and when the
    session started (for the wall-clock column)."""

    run_dir: Path
    preprocess: dict
    dataset_hash: str
    common: dict
    info: dict
    t_start: float


def _epoch_row(epoch, loss, count, train_s, val, val_s, wall) -> dict:
    return {"epoch": epoch, "train_loss": loss, "val_loss": val[0], "val_rmse_steering": val[1],
            "val_rmse_throttle": val[2], "train_seconds": train_s, "val_seconds": val_s,
            "images_per_s": count / max(train_s, 1e-9), "wall_seconds": wall}


def check_distinct_folders(ds) -> None:
    """Refuse a dataset folder given twice, or two folders holding the same recording (a copy):
    its frames would sit on both sides of the split, and the validation loss would lie."""
    seen: dict = {}
    for root in getattr(ds, "roots", []):
        folder, recording = ("folder", Path(root).resolve()), ("recording", dataset_hash(read_manifest(root)))
        for key, why in ((folder, "is the same folder as"), (recording, "holds the same recording (shards) as")):
            if key in seen:
                raise TrainError(f"--data {root} {why} --data {seen[key]}: give each dataset folder once")
        seen[folder] = seen[recording] = root


def train(data, model_kind: str = "pilotnet", out_dir: str | os.PathLike = "runs/pilotnet", preset=None,
          resume: bool = False, cache_dir=None, progress: bool = True, log=print, **overrides) -> TrainResult:
    """Train ``model_kind`` on the dataset ``data`` (folder(s) or opened) into ``out_dir``.

    ``preset`` (a name, a :class:`~e2e_course.presets.Preset` or a whole :class:`TrainConfig`)
    gives the sizes; ``overrides`` are :class:`TrainConfig` fields (``epochs=6``, ``seed=1``,
    ``allow_random_init=True``, ``balance=None`` to switch balancing off, ...).
    ``resume=True`` continues from ``out_dir/last.pt`` with the settings the run started with
    (only ``RESUMABLE_CHANGES`` may differ). Under ``torchrun`` the processes train together
    (:mod:`e2e_course.learn.distributed`); only rank 0 logs and writes.
    """
    t_start, ctx = time.perf_counter(), context()
    log, progress = (log, progress) if ctx.main else (None, False)
    ds = data if isinstance(data, DrivingDataset) else open_dataset(data)
    check_distinct_folders(ds)
    cfg = (replace(preset, model=model_kind, **overrides) if isinstance(preset, TrainConfig)
           else TrainConfig.from_preset(preset, model=model_kind, **overrides))
    run_dir = Path(out_dir)
    if (run_dir / "last.pt").exists() and not resume:
        raise TrainError(f"{run_dir}: already holds a run (last.pt); pass --resume to continue it "
                         "or choose another --out")
    device = start(ctx, pick_device(cfg.device))
    try:
        return _train(ds, cfg, run_dir, Session(device, ctx, cache_dir, progress, log), resume, t_start)
    finally:
        stop(ctx)


def _meta_common(cfg: TrainConfig, ds, weights_info, aug: Augmenter, cached: bool) -> dict:
    """What every checkpoint of the run records besides the model and its validation loss."""
    return dict(weights=weights_info.identity if weights_info else None, preset=cfg.preset,
                weights_pretrained=bool(weights_info.pretrained) if weights_info else None,
                backbone_weights=weights_info.to_dict() if weights_info else None,
                frame_shape=list(ds.frame_shape), backend=ds.manifest.get("backend"),
                view=dataset_view(ds.manifest), train_config=cfg.to_dict(), augmentations=augmentations(aug, cached),
                capture=ds.manifest.get("settings", {}).get("capture"))


def _run_info(cfg: TrainConfig, model, frames: Frames, session: Session, inputs: Inputs, extra: dict) -> dict:
    """The ``info`` block of ``history.json``: what was trained, on what, where."""
    ds, weights_info = frames.ds, extra["weights_info"]
    trainable, frozen = count_parameters(model)
    return {"model_kind": cfg.model, "model_config": model.config, "preprocess": frames.pre.to_dict(),
            "dataset": [str(r) for r in ds.roots] if len(ds.roots) > 1 else str(ds.root),
            "dataset_hash": extra["dataset_hash"], "train_config": cfg.to_dict(), "device": str(session.device),
            "processes": session.ctx.world, "train_frames": int(len(frames.train_idx)),
            "val_frames": int(len(frames.val_idx)), "trainable_params": trainable, "frozen_params": frozen,
            "weights": weights_info.to_dict() if weights_info else None, "feature_cache": inputs.cache_report,
            "feature_seconds": inputs.feature_seconds, "augmenter": asdict(frames.augmenter),
            "augmentations": extra["augmentations"], "variants": list(cfg.variants) if inputs.cache_report else None}


def _train(ds, cfg: TrainConfig, run_dir: Path, session: Session, resume: bool, t_start: float) -> TrainResult:
    ctx, log = session.ctx, session.log
    pre, mhash = preprocess_for(cfg.model, ds, cfg.colour), dataset_hash(ds.manifest)
    pool, val_idx = split_indices(ds, cfg)
    train_idx, _ = balanced(ds, pool, cfg)
    frames = Frames(ds, train_idx, val_idx, pre, cfg.augment or Augmenter.for_view(dataset_view(ds.manifest)), pool)
    model, weights_info = build_model_for(cfg, log)
    model.to(session.device)
    if ctx.main:
        run_dir.mkdir(parents=True, exist_ok=True)
        clear_stale_temps(run_dir)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=cfg.lr)
    cached = is_transfer(cfg.model) and cfg.feature_cache
    common = _meta_common(cfg, ds, weights_info, frames.augmenter, cached)
    state = TrainState()
    if resume and (run_dir / "last.pt").exists():
        state = resume_state(run_dir / "last.pt", model, opt, {"model_kind": cfg.model, "preprocess": pre.to_dict(),
                                                                "dataset_hash": mhash, **common}, log)
    elif resume and log:
        log(f"{shown(run_dir)}: nothing to resume (no last.pt); starting a new run")
    if cfg.init and not state.history:
        warm_start(model, cfg.init, pre.to_dict(), common["weights"], log)
    inputs = (feature_inputs(model, frames, cfg, weights_info, session) if cached
              else frame_inputs(model, frames, cfg, session))
    info = _run_info(cfg, model, frames, session, inputs, {"weights_info": weights_info, "dataset_hash": mhash,
                                                          "augmentations": common["augmentations"]})
    trainable, frozen = info["trainable_params"], info["frozen_params"]
    if log:
        log(f"{cfg.model}: {trainable:,} trainable + {frozen:,} frozen parameters | {len(train_idx)} train / "
            f"{len(val_idx)} val frames | {cfg.epochs} epochs, batch {cfg.batch_size}, device {session.device}"
            + (f", {ctx.world} processes" if ctx.distributed else ""))
    files = RunFiles(run_dir, pre.to_dict(), mhash, common, info, t_start)
    stopped = run_epochs(model, inputs, opt, state, cfg, files, session)
    best, last = run_dir / "best.pt", run_dir / "last.pt"
    wall = state.history[-1]["wall_seconds"] if state.history else state.wall_seconds + time.perf_counter() - t_start
    return TrainResult(run_dir, cfg.model, best if best.exists() else None, last if last.exists() else None,
                       state.history, state.best_epoch, state.best_val, stopped, trainable, frozen, wall,
                       inputs.feature_seconds, info)


def _train_one_epoch(trainer, inputs: Inputs, opt, cfg: TrainConfig, epoch: int, session: Session):
    """(mean loss, frames) of one epoch over every process; raises :class:`NonFiniteLoss`."""
    ctx = session.ctx
    bar = progress_bar(inputs.epoch(epoch), total=inputs.n_batches, desc=f"{cfg.model} epoch {epoch}/{cfg.epochs}",
                       disable=not session.progress, leave=False, unit="batch")
    try:
        loss, count = fit_epoch(trainer, bar, opt, ctx)
    finally:
        bar.close()
    total, count = sum_all([loss * count, count], ctx, reduction_device(ctx, session.device))
    return total / max(count, 1), int(count)


def run_epochs(model, inputs: Inputs, opt, state: TrainState, cfg: TrainConfig, files: RunFiles,
               session: Session = Session()) -> str:
    """The epoch loop with early stopping; returns how it stopped."""
    ctx, log, run_dir = session.ctx, session.log, files.run_dir
    if state.stopped == "early_stopping":
        if log:
            log(f"{shown(run_dir)}: already stopped early at epoch {state.history[-1]['epoch']}; nothing to do")
        return "early_stopping"
    stopped = "completed"
    trainer = wrap(inputs.forward, ctx, next(model.parameters()).device)     # DDP in a distributed run
    for epoch in range(state.start_epoch, cfg.epochs + 1):
        torch.manual_seed(cfg.seed * 1000 + epoch)      # dropout: same stream whether resumed or not
        model.train()
        t0 = time.perf_counter()
        try:
            loss, count = _train_one_epoch(trainer, inputs, opt, cfg, epoch, session)
        except NonFiniteLoss as exc:
            if log:
                log(f"STOPPED: {exc} in epoch {epoch}. Nothing from this epoch was saved; last good checkpoint: "
                    f"{shown(run_dir / 'last.pt') if (run_dir / 'last.pt').exists() else 'none'}")
            return "non_finite_loss"
        train_s = time.perf_counter() - t0
        model.eval()
        val = evaluate_loss(inputs.forward, inputs.val(), ctx, session.device)
        if not math.isfinite(val[0]):
            if log:
                log(f"STOPPED: validation loss is {val[0]} at epoch {epoch}; last good checkpoint kept")
            return "non_finite_loss"
        wall = state.wall_seconds + time.perf_counter() - files.t_start
        row = _epoch_row(epoch, loss, count, train_s, val, time.perf_counter() - t0 - train_s, wall)
        improved = state.update(row)
        early = state.bad_epochs >= cfg.patience and epoch < cfg.epochs
        state.stopped = "early_stopping" if early else None
        meta = make_meta(model, files.preprocess, files.dataset_hash, epoch, val[0], val_rmse_steering=val[1],
                         val_rmse_throttle=val[2], **files.common)
        files.info["stopped"] = "early_stopping" if early else "running"
        if ctx.main:
            save_epoch(run_dir, model, meta, state, opt, improved, files.info)
        if log:
            log(f"epoch {epoch}/{cfg.epochs}: train {loss:.4f}  val {val[0]:.4f}  (RMSE steering "
                f"{val[1]:.1f}/100, throttle {val[2]:.1f}/60)  {train_s:.1f} s, "
                f"{row['images_per_s']:.0f} img/s{'  *best*' if improved else ''}")
        if early:
            if log:
                log(f"early stopping: no improvement for {cfg.patience} epochs (best epoch {state.best_epoch})")
            return "early_stopping"
    if state.start_epoch > cfg.epochs and state.history and log:
        log(f"{shown(run_dir)}: already trained to epoch {state.history[-1]['epoch']}; nothing to do")
    if state.history and ctx.main:
        files.info["stopped"] = stopped
        write_history(run_dir, state.history, files.info)
    return stopped


def load_history(run_dir: str | os.PathLike) -> list:
    """The per-epoch rows of ``run_dir/history.json``."""
    path = Path(run_dir) / "history.json"
    if not path.is_file():
        raise TrainError(f"{path}: no history (has this run trained an epoch?)")
    return json.loads(path.read_text())["epochs"]
