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


def check_mean_baseline(value, data=None, preset=None, seed: int = 0) -> bool:
    """Exercise 1: the validation MSE of always predicting the training frames' mean label
    (normalised labels: steering / 100, throttle / 60; the MSE averages both outputs)."""
    from ..experiments.pipeline import baseline_val_loss
    v = number(value)
    if v is None:
        return not_yet("give one number, the validation MSE; start from "
                                  "y = ds.controls / [100, 60] and y[train_idx].mean(0)")
    try:
        from ..data.dataset import open_dataset
        ds = open_dataset(data if data is not None else _run_folder(preset) / "data")
        want = baseline_val_loss(ds, preset, seed)
    except Exception as exc:          # noqa: BLE001 (a check reports, it never raises)
        return not_yet(f"cannot read the dataset to check against ({type(exc).__name__}: {exc}); "
                                  "run the notebook's first cells (ensure_data) first")
    if _close(v, want, 1e-3, 1e-6):
        return correct(f"{want:.4f}: every model of the notebook must score below it")
    from ..controls import STEERING_MAX, THROTTLE_MAX
    from ..learn.train import TrainConfig, prepare_indices
    train_idx, val_idx, _ = prepare_indices(ds, TrainConfig.from_preset(preset, seed=seed))
    raw = ds.controls
    y = raw / np.array([STEERING_MAX, THROTTLE_MAX], np.float32)
    unnormalised = float(((raw[val_idx] - raw[train_idx].mean(0)) ** 2).mean())
    val_mean = float(((y[val_idx] - y[val_idx].mean(0)) ** 2).mean())
    if _close(v, unnormalised, 1e-3):
        return not_yet("that is the MSE in paper units; divide steering by 100 and throttle by 60 first")
    if _close(v, val_mean, 1e-3):
        return not_yet("that predicts the mean of the validation labels, which a model cannot know; "
                                  "use the mean of the training labels")
    if _close(v, 2 * want, 1e-3):
        return not_yet("you summed the two outputs' errors; the MSE averages them")
    return not_yet(f"{v:g} is not it: the mean of the training labels (balanced training frames, "
                              "normalised), then the squared error on every validation frame, averaged")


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


def check_dropout_run(run_dir=None, dropout: float = 0.3, reference=None, preset=None) -> bool:
    """Exercise 4: a finished PilotNet run in ``run_dir`` trained with ``dropout``; says how its
    best validation loss compares with ``reference`` (default the preset's PilotNet)."""
    run_dir = Path(run_dir) if run_dir is not None else _run_folder(preset) / "exercise-dropout"
    hist = run_dir / "history.json"
    if not hist.is_file():
        return not_yet(f"no run in {run_dir.name}/ yet (no history.json): train PilotNet there with "
                                  f"model_config={{'dropout': {dropout}}}")
    h = json.loads(hist.read_text())
    info, epochs = h.get("info", {}), h.get("epochs", [])
    if info.get("model_kind") != "pilotnet":
        return not_yet(f"this run trained {info.get('model_kind')!r}, not PilotNet")
    got = (info.get("model_config") or {}).get("dropout")
    if got is None or abs(float(got) - dropout) > 1e-9:
        return not_yet(f"this run's dropout is {got}; pass model_config={{'dropout': {dropout}}}")
    want_epochs = (info.get("train_config") or {}).get("epochs")
    if not epochs or (info.get("stopped") not in ("completed", "early_stopping")):
        return not_yet(f"the run has {len(epochs)} of {want_epochs} epochs: let it finish "
                                  "(train(..., resume=True) continues it)")
    best = min(e["val_loss"] for e in epochs)
    ref_dir = Path(reference) if reference is not None else run_dir.parent / "pilotnet"
    ref = None
    if (ref_dir / "history.json").is_file():
        ref = min(e["val_loss"] for e in json.loads((ref_dir / "history.json").read_text())["epochs"])
    gap = [e["train_loss"] - e["val_loss"] for e in epochs]
    words = f"best validation loss {best:.4f}"
    if ref is not None:
        words += f" against {ref:.4f} without dropout ({'lower' if best < ref else 'not lower'})"
    words += (f"; training loss minus validation loss {gap[-1]:+.4f} at the last epoch: dropout is on while "
              "training, so it raises the training loss first")
    return correct(words)
