"""Checks for the exercises of notebook 03 (training PilotNet against transfer models).

Each ``check_*`` function takes the learner's answer, prints whether it is right (with a hint
when it is not) and returns True or False; none raises on a wrong or missing answer (or on a
run folder that is not there yet), so a notebook runs from top to bottom before any exercise
is done. Where an answer depends on the learner's own run, the check computes the right one
from the same run folder (``runs/<preset>/`` unless told otherwise).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .answers import correct, not_yet, number


def _run_folder(preset=None) -> Path:
    from ..notebook import course_root
    from ..presets import get_preset
    return course_root() / "runs" / get_preset(preset).name


def _close(a: float, b: float, rel: float, abs_: float = 0.0) -> bool:
    return abs(a - b) <= max(rel * abs(b), abs_)


def _labels(ds) -> np.ndarray:
    from ..controls import STEERING_MAX, THROTTLE_MAX
    return ds.controls / np.array([STEERING_MAX, THROTTLE_MAX], np.float32)


def throttle_baseline(ds, preset=None, seed: int = 0) -> float:
    """Validation MSE of the throttle output (throttle / 60) when always predicting the training
    frames' mean throttle, on the split ``train`` makes with ``preset`` and ``seed``."""
    from ..learn.train import TrainConfig, prepare_indices
    train_idx, val_idx, _ = prepare_indices(ds, TrainConfig.from_preset(preset, seed=seed))
    y = _labels(ds)[:, 1]
    return float(((y[val_idx] - y[train_idx].mean()) ** 2).mean())


def check_throttle_baseline(value, data=None, preset=None, seed: int = 0) -> bool:
    """Exercise 1: the throttle part alone of the predict-the-mean validation MSE (throttle / 60,
    the training frames' mean throttle predicted for every validation frame)."""
    v = number(value)
    if v is None:
        return not_yet("give one number, the throttle column's validation MSE; start from "
                       "y = ds.controls / [100, 60] and y[train_idx].mean(0)")
    try:
        from ..data.dataset import open_dataset
        from ..learn.train import TrainConfig, prepare_indices
        ds = open_dataset(data if data is not None else _run_folder(preset) / "data")
        want = throttle_baseline(ds, preset, seed)
        train_idx, val_idx, _ = prepare_indices(ds, TrainConfig.from_preset(preset, seed=seed))
    except Exception as exc:          # noqa: BLE001 (a check reports, it never raises)
        return not_yet(f"cannot read the dataset to check against ({type(exc).__name__}: {exc}); "
                       "run the notebook's first cells (ensure_data) first")
    if _close(v, want, 1e-3, 1e-6):
        return correct(f"{want:.4f}: compare it with the models' throttle RMSE (in /60: its square root "
                       f"is {np.sqrt(want) * 60:.1f}); throttle is the output a single frame says least about")
    y, raw = _labels(ds), ds.controls
    mistakes = {
        "that averages both outputs; the exercise asks for the throttle column alone":
            float(((y[val_idx] - y[train_idx].mean(0)) ** 2).mean()),
        "that is the steering column; throttle is the second": float(((y[val_idx, 0] - y[train_idx, 0].mean()) ** 2).mean()),
        "that is the MSE in paper units; divide throttle by 60 first":
            float(((raw[val_idx, 1] - raw[train_idx, 1].mean()) ** 2).mean()),
        "that predicts the mean of the validation labels, which a model cannot know; use the training labels' mean":
            float(((y[val_idx, 1] - y[val_idx, 1].mean()) ** 2).mean()),
    }
    for hint, wrong in mistakes.items():
        if _close(v, wrong, 1e-3, 1e-6):
            return not_yet(hint)
    return not_yet(f"{v:g} is not it: the mean throttle / 60 of the (balanced) training frames, then its "
                   "squared error on every validation frame, averaged")


def head_parameters(in_features: int, hidden=(256, 64)) -> int:
    """Trainable parameters of a :class:`~e2e_course.learn.models.TransferHead` (Linear layers only)."""
    n, total = in_features, 0
    for h in (*hidden, 2):
        total += n * h + h
        n = h
    return total


def check_head_parameters(count, kind: str = "efficientnet_lite0", hidden=(128,)) -> bool:
    """Exercise 2: the trainable parameters of ``kind``'s head with hidden layers ``hidden``."""
    from ..learn.models import INPUT_SHAPE, backbone, build_model, count_parameters, feature_shape
    n = number(count)
    if n is None:
        return not_yet("give one whole number; the head is Linear(features, 128), ReLU, "
                                  "Linear(128, 2) on the flattened backbone features")
    c, h, w = feature_shape(backbone(kind), INPUT_SHAPE)
    feats = c * h * w
    want = head_parameters(feats, hidden)
    if n == want:
        return correct(f"{want:,}: {feats:,} features ({c} x {h} x {w}) x {hidden[0]} weights, plus biases "
                             "and the output layer; the backbone's frozen parameters do not count")
    no_bias = want - sum(hidden) - 2
    if n == no_bias:
        return not_yet("every Linear layer also has one bias per output unit")
    if n == feats * hidden[0]:
        return not_yet("that is the first layer's weights only: add its biases and the output layer")
    trainable, frozen = count_parameters(build_model(kind, hidden=tuple(hidden)))
    if n in (trainable + frozen, frozen):
        return not_yet("count only the head: the backbone is frozen and trains nothing")
    return not_yet(f"the features are {c} x {h} x {w} = {feats:,} numbers per frame; "
                              "a Linear(a, b) layer has a x b weights and b biases")


def check_time_to_reach(seconds, run_dir=None, target=None, preset=None) -> bool:
    """Exercise 3: wall seconds until the run in ``run_dir`` (default the preset's
    EfficientNet-Lite0) first reached validation loss ``target`` (default: predict the mean),
    its one-time feature pass included."""
    from ..report.run_report import time_to_reach
    s = number(seconds)
    if s is None:
        return not_yet("give one number of seconds: the feature pass, then each epoch's train and "
                                  "val seconds, until the first epoch whose val_loss is at most the target")
    run_dir = Path(run_dir) if run_dir is not None else _run_folder(preset) / "efficientnet_lite0"
    done = run_dir / "pipeline_done.json"
    if not done.is_file():
        return not_yet(f"no finished run in {run_dir.name}/ (pipeline_done.json): train it first "
                                  "(ensure_model, section 7)")
    t = json.loads(done.read_text())
    if target is None:
        try:
            from ..data.dataset import open_dataset
            from ..experiments.pipeline import baseline_val_loss
            target = baseline_val_loss(open_dataset(run_dir.parent / "data"), preset, 0)
        except Exception as exc:      # noqa: BLE001
            return not_yet(f"cannot compute the predict-the-mean loss ({type(exc).__name__}); "
                                      "pass target=...")
    want = time_to_reach(t, target)
    if math.isnan(want):
        return not_yet(f"this run never reached {target:.4f}; pick a looser target")
    if _close(s, want, 0.01, 0.05):
        return correct(f"{want:.1f} s, of which {t.get('feature_seconds', 0.0):.1f} s the one-time feature pass")
    without = want - t.get("feature_seconds", 0.0)
    if _close(s, without, 0.01, 0.05) and t.get("feature_seconds", 0.0) > 0:
        return not_yet("add the one-time feature pass (feature_seconds): the head cannot train before it")
    train_only = t.get("feature_seconds", 0.0) + sum(
        h["train_seconds"] for h in _until(t["history"], target))
    if _close(s, train_only, 0.01, 0.05):
        return not_yet("each epoch also spends val_seconds scoring the validation frames: count them")
    return not_yet("add feature_seconds, then train_seconds + val_seconds of each epoch up to and "
                              "including the first whose val_loss is at most the target")


def _until(history: list, target: float) -> list:
    out = []
    for h in history:
        out.append(h)
        if h["val_loss"] <= target + 1e-12:
            break
    return out


def _finished_pilotnet_run(run_dir: Path, preset, train_how: str):
    """(info, epochs) of a finished PilotNet run with the preset's sizes, or the hint saying what is missing."""
    from ..learn.train import TrainConfig
    hist = run_dir / "history.json"
    if not hist.is_file():
        return f"no run in {run_dir.name}/ yet (no history.json): train PilotNet there {train_how}"
    h = json.loads(hist.read_text())
    info, epochs = h.get("info", {}), h.get("epochs", [])
    if info.get("model_kind") != "pilotnet":
        return f"this run trained {info.get('model_kind')!r}, not PilotNet"
    ran, want = info.get("train_config") or {}, TrainConfig.from_preset(preset)
    differ = [k for k in ("preset", "epochs", "batch_size", "lr", "patience", "train_frames", "val_frames")
              if ran.get(k) != getattr(want, k)]
    if differ:
        return (f"this run's {', '.join(differ)} differ from the {want.preset} preset's: train with "
                "preset=preset and no size overrides, so it compares with the default PilotNet")
    if not epochs or info.get("stopped") not in ("completed", "early_stopping"):
        return (f"the run has {len(epochs)} of {want.epochs} epochs: let it finish "
                "(train(..., resume=True) continues it)")
    return info, epochs


def _best_row(epochs: list) -> dict:
    return min(epochs, key=lambda e: e["val_loss"])


def _reference_rows(reference: Path):
    path = reference / "history.json"
    return json.loads(path.read_text())["epochs"] if path.is_file() else None


def check_dropout_run(gap, run_dir=None, dropout: float = 0.3, reference=None, preset=None) -> bool:
    """Exercise 4: a finished PilotNet run in ``run_dir`` trained with ``dropout`` and the preset's
    settings, and ``gap``, the learner's reading of its history: training loss minus validation
    loss at its best epoch. Says how the run compares with ``reference`` (default the preset's PilotNet)."""
    run_dir = Path(run_dir) if run_dir is not None else _run_folder(preset) / "exercise-dropout"
    run = _finished_pilotnet_run(run_dir, preset, f"with model_config={{'dropout': {dropout}}}")
    if isinstance(run, str):
        return not_yet(run)
    info, epochs = run
    got = (info.get("model_config") or {}).get("dropout")
    if got is None or abs(float(got) - dropout) > 1e-9:
        return not_yet(f"this run's dropout is {got}; pass model_config={{'dropout': {dropout}}}")
    g = number(gap)
    if g is None:
        return not_yet("the run is right; now give one number from its history.json: train_loss - val_loss "
                       "at the epoch with the lowest val_loss")
    best = _best_row(epochs)
    want = best["train_loss"] - best["val_loss"]
    if not _close(g, want, 1e-3, 1e-5):
        last = epochs[-1]["train_loss"] - epochs[-1]["val_loss"]
        if _close(g, last, 1e-3, 1e-5) and epochs[-1] is not best:
            return not_yet("that is the last epoch's; take the epoch with the lowest val_loss")
        if _close(g, -want, 1e-3, 1e-5):
            return not_yet("the sign: training loss minus validation loss")
        return not_yet("read history.json's epochs: the row with the lowest val_loss, its train_loss - val_loss")
    words = f"train - val {want:+.4f} at epoch {best['epoch']}, best validation loss {best['val_loss']:.4f}"
    ref_rows = _reference_rows(Path(reference) if reference is not None else run_dir.parent / "pilotnet")
    if ref_rows:
        r = _best_row(ref_rows)
        words += (f"; without dropout {r['train_loss'] - r['val_loss']:+.4f} and {r['val_loss']:.4f} "
                  f"(validation {'lower' if best['val_loss'] < r['val_loss'] else 'not lower'} with dropout)")
    return correct(words + ": dropout is on only while training, so it raises the training loss first; whether "
                   "the validation loss gains is what the run measures")


def steering_bias_of(checkpoint, ds, indices) -> float:
    """Mean predicted minus mean labelled steering (paper units) of a checkpoint on frames ``indices``."""
    from ..learn.checkpoint import load_model
    from ..learn.diagnose import predict_frames
    model, meta = load_model(checkpoint)
    pred = predict_frames(model, meta, ds, indices)
    return float((pred[:, 0] - ds.controls[np.asarray(indices), 0]).mean())


def _no_flip_facts(run_dir: Path, data, preset, seed: int) -> dict:
    from ..data.dataset import open_dataset
    from ..learn.train import TrainConfig, prepare_indices
    ds = open_dataset(data if data is not None else run_dir.parent / "data")
    train_idx, val_idx, _ = prepare_indices(ds, TrainConfig.from_preset(preset, seed=seed))
    return {"ds": ds, "val_idx": val_idx, "bias": steering_bias_of(run_dir / "best.pt", ds, val_idx),
            "train_mean": float(ds.controls[train_idx, 0].mean()), "val_mean": float(ds.controls[val_idx, 0].mean())}


def check_no_flip_run(predicted, measured, run_dir=None, data=None, reference=None, preset=None) -> bool:
    """Exercise 6 (predict, then measure): PilotNet trained without the flip augmentation into
    ``run_dir`` (default ``runs/<preset>/exercise-no-flip``) with the preset's settings. ``predicted``:
    the learner's prediction, written first, of its steering bias on the validation frames (mean
    predicted minus mean labelled steering, paper units); ``measured``: the bias computed from the
    run's ``best.pt``, which must match the check's own computation."""
    p = number(predicted)
    if p is None:
        return not_yet("write your prediction first: one number, the no-flip run's steering bias (paper units)")
    run_dir = Path(run_dir) if run_dir is not None else _run_folder(preset) / "exercise-no-flip"
    run = _finished_pilotnet_run(run_dir, preset, "with augment=Augmenter.for_view(VIEW, p_flip=0.0)")
    if isinstance(run, str):
        return not_yet(run)
    from ..data.augment import Augmenter
    info, epochs = run
    aug, default = info.get("augmentations") or {}, Augmenter()
    if aug.get("flip") != 0 or aug.get("dark") != default.p_darken or aug.get("shift") or aug.get("shadow"):
        return not_yet(f"this run's augmentations are {aug}: switch off the flip only (p_flip=0.0), keep the "
                       "default darkening")
    m = number(measured)
    if m is None:
        return not_yet("now measure: load_model(run/'best.pt'), predict_frames(...) on val_idx, then the mean of "
                       "predicted minus labelled steering")
    try:
        facts = _no_flip_facts(run_dir, data, preset, int((info.get("train_config") or {}).get("seed", 0)))
    except Exception as exc:          # noqa: BLE001 (a check reports, it never raises)
        return not_yet(f"cannot recompute the bias ({type(exc).__name__}: {exc}); pass data=DATA")
    if not _close(m, facts["bias"], 0.01, 0.05):
        if _close(m, -facts["bias"], 0.01, 0.05):
            return not_yet("the sign: predicted minus labelled")
        return not_yet("that is not this run's bias on the validation frames of section 4: mean of "
                       "pred[:, 0] - ds.controls[val_idx, 0], in paper units (out of 100)")
    words = (f"the run steers {facts['bias']:+.1f} off the labels on average (you predicted {p:+.1f}); its "
             f"training frames' mean steering is {facts['train_mean']:+.1f}, the validation frames' "
             f"{facts['val_mean']:+.1f}")
    ref = Path(reference) if reference is not None else run_dir.parent / "pilotnet"
    if (ref / "best.pt").is_file():
        ref_bias = steering_bias_of(ref / "best.pt", facts["ds"], facts["val_idx"])
        ref_rows = _reference_rows(ref)
        words += f"; the default PilotNet (flips on) {ref_bias:+.1f}"
        if ref_rows:
            words += (f", best validation loss {_best_row(epochs)['val_loss']:.4f} without flips against "
                      f"{_best_row(ref_rows)['val_loss']:.4f} with them")
    return correct(words + ". Without flips nothing evens out the recording's lean, so the model may keep it: "
                   "on validation drives of the same course that can even help; on a road curving the other "
                   "way it would not")
