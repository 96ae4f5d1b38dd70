"""Training PilotNet and the VGG-19 head the paper's way: MSE, Adam, batch 128, up to 20
epochs, early stopping (notebook 03; ``e2e-course train``; the pipeline of notebook 04).

Both models get the same frames: the same episode-level split, the same balancing, the
same augmentation probabilities. The run folder holds ``best.pt`` (lowest validation loss),
``last.pt`` (model + optimizer + history, for ``resume=True``), ``history.json`` and
``history.csv``. VGG-19's frozen conv features come from :mod:`e2e_course.features`.
"""
from __future__ import annotations

import csv
import io
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from .augment import Augmenter
from .balance import BalanceConfig, balance
from .checkpoint import (CheckpointError, check_compatible, dataset_hash, load_checkpoint, make_meta,
                         save_checkpoint)
from .controls import STEERING_MAX, THROTTLE_MAX
from .data import FrameDataset, make_loader, split_by_episode
from .dataset import DrivingDataset, open_dataset
from .models import build_model, count_parameters
from .preprocess import config_for_dataset
from .presets import get_preset
from .recorder import atomic_write_bytes, atomic_write_json

# The colour pipeline per model (notebook 03 explains the choice for VGG-19).
DEFAULT_COLOUR = {"pilotnet": "yuv", "vgg19": "rgb_imagenet"}
HISTORY_FIELDS = ("epoch", "train_loss", "val_loss", "val_rmse_steering", "val_rmse_throttle",
                  "train_seconds", "val_seconds", "images_per_s", "wall_seconds")


class TrainError(RuntimeError):
    """A run that cannot start or go on (run folder in use, nothing to resume, ...)."""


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
    feature_seconds: float = 0.0  # VGG-19: computing the frozen features (0 on a cache hit)
    info: dict = field(default_factory=dict)

    @property
    def best_rmse(self) -> tuple[float, float]:
        """(steering, throttle) validation RMSE in paper units at the best epoch."""
        row = next((h for h in self.history if h["epoch"] == self.best_epoch), None)
        return (row["val_rmse_steering"], row["val_rmse_throttle"]) if row else (math.nan, math.nan)


def pick_device(device=None) -> torch.device:
    """``device`` if given, else CUDA when present, else CPU."""
    if device is not None:
        return torch.device(device)
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def _loss(pred: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    return F.mse_loss(pred, y)


def _subset(idx: np.ndarray, n: int | None, seed: int) -> np.ndarray:
    if n is None or len(idx) <= n:
        return idx
    return np.sort(np.random.default_rng(seed).choice(idx, size=n, replace=False))


def prepare_indices(ds, preset, seed: int = 0, balance_config: BalanceConfig | None = BalanceConfig(),
                    val_fraction: float | None = None, train_frames: int | None = None,
                    val_frames: int | None = None):
    """(train indices after balancing, val indices, balance report): the frames both models share.

    Episode-level split at the preset's train:val ratio; each side capped at the preset's
    frame counts (random frames within the side); balancing on the training side only.
    """
    split = split_by_episode(ds, val_fraction=val_fraction, ratio=(preset.train_frames, preset.val_frames), seed=seed)
    train_idx = _subset(split.train, train_frames or preset.train_frames, seed)
    val_idx = _subset(split.val, val_frames or preset.val_frames, seed + 1)
    report = None
    if balance_config is not None:
        train_idx, report = balance(ds.controls, ds.strategies, balance_config, seed=seed, indices=train_idx)
    return train_idx, val_idx, report


class _FeatureBatches:
    """Batches of cached VGG-19 features: each frame's variant drawn per epoch like the Augmenter."""

    def __init__(self, fs, labels: np.ndarray, indices, variants_p: dict, batch_size: int, seed: int, device):
        self.fs, self.labels, self.indices = fs, labels, np.asarray(indices)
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
            k = order[s:s + self.batch_size]
            idx, var = self.indices[k], choice[s:s + self.batch_size]
            x = np.empty((len(k), *self.arrays[self.names[0]].shape[1:]), np.float32)
            y = self.labels[idx].copy()
            for j, name in enumerate(self.names):
                m = var == j
                if m.any():
                    x[m] = self.arrays[name][self.rows[name][k[m]]]
                    if "flip" in name:
                        y[m, 0] *= -1
            yield torch.from_numpy(x).to(self.device), torch.from_numpy(y).to(self.device)

    def __len__(self):
        return math.ceil(len(self.indices) / self.batch_size)


def _variant_probabilities(variants, aug: Augmenter) -> dict:
    pf = aug.p_flip if "flip" in variants else 0.0
    pd = aug.p_darken if "dark" in variants else 0.0
    p = {"original": (1 - pf) * (1 - pd), "flip": pf * (1 - pd), "dark": (1 - pf) * pd, "flip_dark": pf * pd}
    return {v: p[v] for v in variants if p[v] > 0}


@torch.no_grad()
def _evaluate(forward, batches) -> tuple[float, float, float]:
    """(MSE normalised, steering RMSE, throttle RMSE in paper units) over all batches."""
    se, n = torch.zeros(2, dtype=torch.float64), 0
    for x, y in batches:
        se += ((forward(x).float() - y) ** 2).sum(0).double().cpu()
        n += len(y)
    mse = se / max(n, 1)
    return float(mse.mean()), float(mse[0].sqrt()) * STEERING_MAX, float(mse[1].sqrt()) * THROTTLE_MAX


def _write_history(run_dir: Path, history: list, info: dict) -> None:
    atomic_write_json(run_dir / "history.json", {"info": info, "epochs": history})
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=HISTORY_FIELDS, extrasaction="ignore")
    w.writeheader()
    w.writerows(history)
    atomic_write_bytes(run_dir / "history.csv", lambda f: f.write(buf.getvalue().encode()))


def train(data, model_kind: str = "pilotnet", out_dir: str | os.PathLike = "runs/pilotnet", preset=None,
          epochs: int | None = None, batch_size: int | None = None, resume: bool = False,
          weights: str | os.PathLike | None = None, allow_random_init: bool = False, lr: float = 1e-3,
          patience: int | None = None, seed: int = 0, device=None, model_config: dict | None = None,
          colour: str | None = None, balance_config: BalanceConfig | None = BalanceConfig(),
          augmenter: Augmenter | None = None, val_fraction: float | None = None,
          train_frames: int | None = None, val_frames: int | None = None,
          feature_cache: bool = True, variants=("original", "flip"), cache_dir=None,
          num_workers: int = 0, progress: bool = True, log=print) -> TrainResult:
    """Train ``model_kind`` ("pilotnet" or "vgg19") on the dataset ``data`` (folder or opened).

    ``preset`` (name or :class:`~e2e_course.presets.Preset`) gives epochs, batch size,
    patience and frame counts; the keyword arguments override it. ``resume=True`` continues
    from ``out_dir/last.pt``. VGG-19 needs ImageNet weights (``weights`` path or torchvision's
    cache) unless ``allow_random_init``; ``feature_cache=False`` reruns the frozen convs on
    every batch (the slow way, for comparison).
    """
    t_start = time.perf_counter()
    ds = data if isinstance(data, DrivingDataset) else open_dataset(data)
    preset = preset if hasattr(preset, "epochs") else get_preset(preset)
    epochs = int(epochs or preset.epochs)
    batch_size = int(batch_size or preset.batch_size)
    patience = int(patience if patience is not None else preset.patience)
    dev = pick_device(device)
    run_dir = Path(out_dir)
    last_path, best_path = run_dir / "last.pt", run_dir / "best.pt"
    if last_path.exists() and not resume:
        raise TrainError(f"{run_dir}: already holds a run (last.pt); pass --resume to continue it "
                         "or choose another --out")

    config = config_for_dataset(ds, colour=colour or DEFAULT_COLOUR.get(model_kind, "yuv"))
    mhash = dataset_hash(ds.manifest)
    train_idx, val_idx, report = prepare_indices(ds, preset, seed, balance_config, val_fraction,
                                                 train_frames, val_frames)
    augmenter = augmenter or Augmenter.for_backend(ds.manifest.get("backend", "highway"))
    torch.manual_seed(seed)
    model = build_model(model_kind, **(model_config or {}))
    weights_info = None
    if model_kind == "vgg19":
        from .weights import load_vgg19_weights
        weights_info = load_vgg19_weights(model, weights, allow_random_init=allow_random_init, seed=seed)
        if not weights_info.pretrained and log:
            log("WARNING: VGG-19 conv layers are RANDOM (no ImageNet weights; allow_random_init=True). "
                "This run tests the code path, not transfer learning.")
    model.to(dev)
    run_dir.mkdir(parents=True, exist_ok=True)
    trainable, frozen = count_parameters(model)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=lr)

    history, best_val, best_epoch, bad_epochs, start_epoch, prior_wall = [], math.inf, None, 0, 1, 0.0
    if resume and last_path.exists():
        ckpt = load_checkpoint(last_path)
        check_compatible(ckpt["meta"], last_path, model_kind=model_kind, preprocess=config.to_dict(),
                         dataset_hash=mhash)
        if ckpt["meta"].get("weights") != (weights_info.identity if weights_info else None):
            raise CheckpointError(f"{last_path}: trained with weights {ckpt['meta'].get('weights')}, "
                                  f"this run has {weights_info.identity if weights_info else None}")
        state = ckpt.get("train_state")
        if not isinstance(state, dict) or "optimizer" not in state:
            raise CheckpointError(f"{last_path}: no train_state (optimizer, history) to resume from")
        try:
            model.load_state_dict(ckpt["state_dict"])
            opt.load_state_dict(state["optimizer"])
        except (RuntimeError, ValueError, KeyError) as exc:
            raise CheckpointError(f"{last_path}: cannot resume ({str(exc).splitlines()[0]})") from None
        history = list(state["history"])
        best_val, best_epoch, bad_epochs = float(state["best_val"]), state["best_epoch"], int(state["bad_epochs"])
        start_epoch = int(ckpt["meta"]["epoch"]) + 1
        prior_wall = float(state.get("wall_seconds", 0.0))
        if log:
            log(f"resuming {run_dir} after epoch {start_epoch - 1} (best val {best_val:.4f} at epoch {best_epoch})")
        if state.get("stopped") == "early_stopping":
            start_epoch = epochs + 1  # nothing more to do: it already stopped early
    elif resume and log:
        log(f"{run_dir}: nothing to resume (no last.pt); starting a new run")

    # -- inputs: cached features for VGG-19, frames otherwise ---------------------------------
    feature_seconds, fs = 0.0, None
    labels = (ds.controls / np.array([STEERING_MAX, THROTTLE_MAX], np.float32)).astype(np.float32)
    if model_kind == "vgg19" and feature_cache:
        from .features import cached_features
        fs = cached_features(ds, model.features, config, weights_info.identity, variants, cache_dir,
                             augment_indices=train_idx, device=dev, progress=progress, log=log)
        feature_seconds = fs.seconds
        train_batches = _FeatureBatches(fs, labels, train_idx, _variant_probabilities(variants, augmenter),
                                        batch_size, seed, dev)
        val_batches = _FeatureBatches(fs, labels, val_idx, {"original": 1.0}, batch_size, seed, dev)
        forward = model.head
        epoch_batches = lambda e: train_batches.epoch(e)              # noqa: E731
        val_iter = lambda: val_batches.epoch(0, shuffle=False)        # noqa: E731
        n_batches = len(train_batches)
    else:
        forward = model

        def epoch_batches(e):
            fd = FrameDataset(ds, train_idx, config, augmenter, seed=seed * 1000 + e)
            for x, y in make_loader(fd, batch_size=batch_size, shuffle=True, seed=seed * 1000 + e,
                                    num_workers=num_workers):
                yield x.to(dev), y.to(dev)

        val_loader = make_loader(FrameDataset(ds, val_idx, config, None), batch_size=batch_size, shuffle=False)
        val_iter = lambda: ((x.to(dev), y.to(dev)) for x, y in val_loader)  # noqa: E731
        n_batches = math.ceil(len(train_idx) / batch_size)

    info = {"model_kind": model_kind, "model_config": model.config, "preprocess": config.to_dict(),
            "dataset": str(ds.root), "dataset_hash": mhash, "preset": preset.name, "epochs": epochs,
            "batch_size": batch_size, "lr": lr, "patience": patience, "seed": seed, "device": str(dev),
            "train_frames": int(len(train_idx)), "val_frames": int(len(val_idx)),
            "trainable_params": trainable, "frozen_params": frozen,
            "weights": weights_info.to_dict() if weights_info else None,
            "feature_cache": (fs.report() if fs else None), "feature_seconds": feature_seconds,
            "augmenter": asdict(augmenter), "variants": list(variants) if fs else None,
            "balance": balance_config.to_dict() if balance_config else None}
    if log:
        log(f"{model_kind}: {trainable:,} trainable + {frozen:,} frozen parameters | {len(train_idx)} train / "
            f"{len(val_idx)} val frames | {epochs} epochs, batch {batch_size}, device {dev}")

    from tqdm import tqdm
    stopped = "early_stopping" if resume and last_path.exists() and start_epoch > epochs and bad_epochs >= patience \
        else "completed"
    for epoch in range(start_epoch, epochs + 1):
        torch.manual_seed(seed * 1000 + epoch)      # dropout: same stream whether resumed or not
        model.train()
        t0 = time.perf_counter()
        total, count, bad = 0.0, 0, None
        bar = tqdm(epoch_batches(epoch), total=n_batches, desc=f"{model_kind} epoch {epoch}/{epochs}",
                   disable=not progress, leave=False, unit="batch")
        for b, (x, y) in enumerate(bar):
            loss = _loss(forward(x), y)
            if not torch.isfinite(loss):
                bad = (epoch, b, loss.item())
                break
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total, count = total + loss.item() * len(y), count + len(y)
            bar.set_postfix(loss=f"{total / count:.4f}")
        bar.close()
        if bad is not None:
            stopped = "non_finite_loss"
            if log:
                log(f"STOPPED: loss became {bad[2]} at epoch {bad[0]}, batch {bad[1]} (try a lower learning "
                    f"rate). Nothing from this epoch was saved; last good checkpoint: "
                    f"{last_path if last_path.exists() else 'none'}")
            break
        train_seconds = time.perf_counter() - t0
        model.eval()
        t1 = time.perf_counter()
        val_loss, rmse_s, rmse_t = _evaluate(forward, val_iter())
        val_seconds = time.perf_counter() - t1
        wall = prior_wall + (time.perf_counter() - t_start)
        row = {"epoch": epoch, "train_loss": total / max(count, 1), "val_loss": val_loss,
               "val_rmse_steering": rmse_s, "val_rmse_throttle": rmse_t, "train_seconds": train_seconds,
               "val_seconds": val_seconds, "images_per_s": count / max(train_seconds, 1e-9), "wall_seconds": wall}
        if not math.isfinite(val_loss):
            stopped = "non_finite_loss"
            if log:
                log(f"STOPPED: validation loss is {val_loss} at epoch {epoch}; last good checkpoint kept")
            break
        history.append(row)
        improved = val_loss < best_val
        if improved:
            best_val, best_epoch, bad_epochs = val_loss, epoch, 0
        else:
            bad_epochs += 1
        meta = make_meta(model, config.to_dict(), mhash, epoch, val_loss,
                         weights=weights_info.identity if weights_info else None,
                         weights_pretrained=bool(weights_info.pretrained) if weights_info else None,
                         val_rmse_steering=rmse_s, val_rmse_throttle=rmse_t, preset=preset.name,
                         frame_shape=list(ds.frame_shape), backend=ds.manifest.get("backend"))
        if improved:
            save_checkpoint(best_path, model, meta)
        early = bad_epochs >= patience and epoch < epochs
        state = {"optimizer": opt.state_dict(), "history": history, "best_val": best_val, "best_epoch": best_epoch,
                 "bad_epochs": bad_epochs, "wall_seconds": wall,
                 "stopped": "early_stopping" if early else None}
        save_checkpoint(last_path, model, meta, train_state=state)
        _write_history(run_dir, history, info)
        if log:
            log(f"epoch {epoch}/{epochs}: train {row['train_loss']:.4f}  val {val_loss:.4f}  (RMSE steering "
                f"{rmse_s:.1f}/100, throttle {rmse_t:.1f}/60)  {train_seconds:.1f} s, "
                f"{row['images_per_s']:.0f} img/s{'  *best*' if improved else ''}")
        if early:
            stopped = "early_stopping"
            if log:
                log(f"early stopping: no improvement for {patience} epochs (best epoch {best_epoch})")
            break
    if start_epoch > epochs and history and log:
        log(f"{run_dir}: already trained to epoch {history[-1]['epoch']}; nothing to do")
    if history and (run_dir / "history.json").exists():
        info["stopped"] = stopped
        _write_history(run_dir, history, info)
    wall = history[-1]["wall_seconds"] if history else prior_wall + time.perf_counter() - t_start
    return TrainResult(run_dir, model_kind, best_path if best_path.exists() else None,
                       last_path if last_path.exists() else None, history, best_epoch, best_val, stopped,
                       trainable, frozen, wall, feature_seconds, info)


def load_history(run_dir: str | os.PathLike) -> list:
    """The per-epoch rows of ``run_dir/history.json``."""
    import json
    path = Path(run_dir) / "history.json"
    if not path.is_file():
        raise TrainError(f"{path}: no history (has this run trained an epoch?)")
    return json.loads(path.read_text())["epochs"]
