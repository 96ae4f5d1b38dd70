"""Train one model in a run folder, or find it trained there: what the pipeline, the Fig. 9 rounds
and the notebooks call (notebook 03). The result is kept as ``pipeline_done.json`` beside the
checkpoints, so a second call returns at once."""
from __future__ import annotations

import json
from pathlib import Path

from ..files import atomic_write_json, shown
from .train import TrainConfig, TrainError, train

DONE_FILE = "pipeline_done.json"


def read_done(run_dir) -> dict | None:
    """What :func:`train_one` kept in ``run_dir``, or None when it has not finished there."""
    path = Path(run_dir) / DONE_FILE
    return json.loads(path.read_text()) if path.is_file() else None


# The settings a finished run must share with the call that finds it (device, weights file, patience
# and the like may differ); ``init`` counts only as warm start or not, since run folders may move.
CHECKED_SETTINGS = ("model", "preset", "epochs", "batch_size", "lr", "seed", "train_frames", "val_frames",
                    "val_fraction", "split_folders", "colour", "model_config", "balance", "augment", "feature_cache",
                    "variants")


def _settings(train_config: dict) -> dict:
    d = json.loads(json.dumps({k: train_config.get(k) for k in CHECKED_SETTINGS}))
    return {**d, "warm start": train_config.get("init") is not None}


def check_same_settings(run_dir: Path, config: TrainConfig) -> None:
    """Raise :class:`TrainError` when the finished run in ``run_dir`` was trained with other settings."""
    history = run_dir / "history.json"
    if not history.is_file():
        return
    old = _settings(json.loads(history.read_text()).get("info", {}).get("train_config", {}))
    new = _settings(config.to_dict())
    for key in new:
        if old[key] != new[key]:
            raise TrainError(f"{shown(run_dir)}: trained earlier with {key}={old[key]!r}, asked for {new[key]!r}; "
                             "move the folder aside or choose another --out (nothing was changed)")


def train_one(data, run_dir, config: TrainConfig, progress: bool = True, log=print) -> dict:
    """Train ``config.model`` on ``data`` into ``run_dir`` (or resume it); returns what the report needs.
    A run finished there with the same settings is returned as it is; with others, refused."""
    run_dir = Path(run_dir)
    done = read_done(run_dir)
    if done is not None:
        check_same_settings(run_dir, config)
        log(f"[2/5] train {config.model}: done earlier (best epoch {done['best_epoch']}), skipped")
        return {**done, "checkpoint": str(run_dir / "best.pt")}       # wherever the run folder is now
    log(f"[2/5] train {config.model} -> {shown(run_dir)}")
    r = train(data, config.model, run_dir, preset=config, resume=(run_dir / "last.pt").exists(),
              progress=progress, log=log)
    rs, rt = r.best_rmse
    w = r.info.get("weights") or {}
    done = {"best_epoch": r.best_epoch, "best_val_loss": r.best_val_loss, "rmse_steering": rs, "rmse_throttle": rt,
            "trainable": r.trainable_params, "frozen": r.frozen_params, "seconds": r.wall_seconds,
            "feature_seconds": r.feature_seconds, "stopped": r.stopped, "checkpoint": str(r.best_checkpoint),
            "pretrained": w.get("pretrained", True) if w else None,
            "weights_label": ("ImageNet" if w.get("pretrained") else "random filters") if w else "from scratch",
            "augmentations": r.info.get("augmentations"), "history": r.history}
    atomic_write_json(run_dir / DONE_FILE, done)
    return done
