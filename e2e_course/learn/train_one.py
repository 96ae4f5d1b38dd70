"""Train one model in a run folder, or find it trained there: what the pipeline, the Fig. 9 rounds
and the notebooks call (notebook 03). The result is kept as ``pipeline_done.json`` beside the
checkpoints, so a second call returns at once."""
from __future__ import annotations

import json
from pathlib import Path

from ..files import atomic_write_json, shown
from .train import FINISHED_RUN_CHANGES, TrainConfig, TrainError, settings_differ, train

DONE_FILE = "pipeline_done.json"


def read_done(run_dir) -> dict | None:
    """What :func:`train_one` kept in ``run_dir``, or None when it has not finished there."""
    path = Path(run_dir) / DONE_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def _as_finished(train_config: dict) -> dict:
    """A run's settings as a finished run is matched on: ``init`` as whether it was warm-started."""
    return {**{k: v for k, v in train_config.items() if k != "init"}, "warm start": train_config.get("init") is not None}


def check_same_settings(run_dir: Path, config: TrainConfig) -> None:
    """Raise :class:`TrainError` when the finished run in ``run_dir`` was trained with other settings."""
    history = run_dir / "history.json"
    if not history.is_file():
        return
    old = _as_finished(json.loads(history.read_text()).get("info", {}).get("train_config", {}))
    new = _as_finished(config.to_dict())
    key = settings_differ(old, new, FINISHED_RUN_CHANGES)
    if key is not None:
        raise TrainError(f"{shown(run_dir)}: trained earlier with {key}={old.get(key)!r}, asked for {new.get(key)!r}; "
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
