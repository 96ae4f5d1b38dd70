"""Checkpoints: a model's trained weights plus everything needed to use it again (notebook 03).

The metadata carries the model kind and settings, the pre-processing config (so the model
driver of notebook 04 pre-processes exactly as training did), the label scaling, the view and
frame shape, the dataset manifest hash and the package version. A transfer model's checkpoint
holds only its trained head and the identity of its frozen backbone's weights (which file,
its sha256): loading rebuilds the backbone from those weights and refuses other ones, so
``best.pt`` is a few MB instead of carrying 80 MB of frozen VGG-19 convolutions. Files are
written atomically and read with ``torch.load(weights_only=True)``: plain tensors, numbers and
strings, never pickled code. Each file carries the sha256 of its content (every tensor's bytes,
the metadata and the training state), checked on load: a damaged file that torch would still
read (zeroed or overwritten bytes inside a tensor) is an error, not silently wrong weights.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

import torch

from .._version import __version__
from ..errors import CourseError
from ..files import atomic_write_bytes
from .models import MODEL_KINDS, ModelError, build_model, is_transfer, model_kind
from .weights import WeightsError, restore_backbone

FORMAT = "e2e_course.learn.checkpoint"
FORMAT_VERSION = 3          # 2: transfer models keep their head only; 3: a content hash (sha256)
LABEL_SCALE = {"steering": 100.0, "throttle": 60.0}   # network output x scale = paper units
REQUIRED = ("model_kind", "model_config", "preprocess", "label_scale", "dataset_hash",
            "package_version", "epoch", "val_loss")
_VOLATILE = ("updated", "created", "package_version")


class CheckpointError(CourseError, ValueError):
    """A checkpoint that is corrupt, incomplete or does not fit what it is used for."""


class CorruptCheckpoint(CheckpointError):
    """A checkpoint file whose bytes are damaged: unreadable, or its content hash does not match."""


def content_hash(obj: dict) -> str:
    """sha256 of a checkpoint's content (all but its ``sha256`` field): tensors by dtype, shape and
    bytes, everything else by type and value, dict keys in sorted order."""
    h = hashlib.sha256()
    _feed(h, {k: v for k, v in obj.items() if k != "sha256"})
    return h.hexdigest()


def _feed(h, x) -> None:
    if isinstance(x, torch.Tensor):
        t = x.detach().cpu().contiguous().reshape(-1)
        h.update(f"T{t.dtype}{tuple(x.shape)};".encode())
        h.update(t.view(torch.uint8).numpy().tobytes())
    elif isinstance(x, dict):
        h.update(b"{")
        for k in sorted(x, key=repr):
            h.update(f"{k!r}:".encode())
            _feed(h, x[k])
        h.update(b"}")
    elif isinstance(x, (list, tuple)):
        h.update(b"[")
        for v in x:
            _feed(h, v)
        h.update(b"]")
    else:
        h.update(f"{type(x).__name__}={x!r};".encode())


def seal(obj: dict) -> dict:
    """``obj`` with its ``sha256`` field (re)computed: what :func:`save_checkpoint` writes."""
    return {**obj, "sha256": content_hash(obj)}


def dataset_hash(manifest: dict) -> str:
    """Short sha256 of a dataset manifest (timestamps left out: same frames, same hash)."""
    clean = {k: v for k, v in manifest.items() if k not in _VOLATILE}
    return hashlib.sha256(json.dumps(clean, sort_keys=True).encode()).hexdigest()[:16]


def make_meta(model, preprocess: dict, dataset_hash: str, epoch: int, val_loss: float, **extra) -> dict:
    """The metadata dict for :func:`save_checkpoint` (``extra``: weights identity, history, ...)."""
    meta = {"model_kind": model_kind(model), "model_config": dict(model.config),
            "preprocess": dict(preprocess), "label_scale": dict(LABEL_SCALE),
            "outputs": ["steering", "throttle"], "dataset_hash": dataset_hash,
            "package_version": __version__, "epoch": int(epoch), "val_loss": float(val_loss),
            "saved": time.strftime("%Y-%m-%dT%H:%M:%S")}
    meta.update(extra)
    return meta


def save_checkpoint(path: str | os.PathLike, model, meta: dict, train_state: dict | None = None) -> Path:
    """Write ``{state_dict, meta[, train_state]}`` atomically (temp file, fsync, rename).

    ``train_state`` (optimizer state, history, early-stopping counters) makes it resumable.
    """
    missing = [k for k in REQUIRED if k not in meta]
    if missing:
        raise CheckpointError(f"{path}: metadata lacks {', '.join(missing)}")
    path = Path(path)
    obj = {"format": FORMAT, "format_version": FORMAT_VERSION, "meta": meta, "state_dict": trained_state(model)}
    if train_state is not None:
        obj["train_state"] = train_state
    sealed = seal(obj)
    atomic_write_bytes(path, lambda f: torch.save(sealed, f))
    return path


def load_checkpoint(path: str | os.PathLike, map_location="cpu") -> dict:
    """Read and validate a checkpoint file; :class:`CheckpointError` names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    with open(path, "rb") as f:
        if f.read(4) != b"PK\x03\x04":
            raise CorruptCheckpoint(f"{path}: not a checkpoint (not a torch.save zip file; corrupt or another format)")
    try:
        obj = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged zip/pickle
        first = (str(exc).split(". ")[0].splitlines() or [""])[0]
        raise CorruptCheckpoint(f"{path}: corrupt or truncated checkpoint ({type(exc).__name__}: {first})") from None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an e2e_course checkpoint (no format={FORMAT!r} field)")
    if obj.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format_version {obj.get('format_version')!r}, "
                              f"this package reads {FORMAT_VERSION}")
    if obj.get("sha256") != content_hash(obj):
        raise CorruptCheckpoint(f"{path}: corrupt checkpoint (its content does not match the sha256 it was saved "
                                "with: damaged bytes)")
    meta = obj.get("meta")
    if not isinstance(meta, dict):
        raise CheckpointError(f"{path}: missing field 'meta'")
    missing = [k for k in REQUIRED if k not in meta]
    if missing:
        raise CheckpointError(f"{path}: metadata is missing field(s) {', '.join(missing)}")
    if meta["model_kind"] not in MODEL_KINDS:
        raise CheckpointError(f"{path}: model_kind {meta['model_kind']!r}, expected one of {MODEL_KINDS}")
    if meta["label_scale"] != LABEL_SCALE:
        raise CheckpointError(f"{path}: label_scale {meta['label_scale']}, this package uses {LABEL_SCALE}")
    if not isinstance(obj.get("state_dict"), dict):
        raise CheckpointError(f"{path}: missing field 'state_dict'")
    return obj


def check_compatible(meta: dict, path="checkpoint", model_kind: str | None = None,
                     preprocess: dict | None = None, dataset_hash: str | None = None) -> None:
    """Raise :class:`CheckpointError` where ``meta`` differs from what the caller expects."""
    if model_kind is not None and meta["model_kind"] != model_kind:
        raise CheckpointError(f"{path}: checkpoint is a {meta['model_kind']} model, not {model_kind}")
    if preprocess is not None and dict(meta["preprocess"]) != dict(preprocess):
        diff = sorted(k for k in set(meta["preprocess"]) | set(preprocess)
                      if meta["preprocess"].get(k) != preprocess.get(k))
        raise CheckpointError(f"{path}: pre-processing differs from this run in {', '.join(diff)} "
                              f"(checkpoint {[meta['preprocess'].get(k) for k in diff]}, "
                              f"now {[preprocess.get(k) for k in diff]})")
    if dataset_hash is not None and meta["dataset_hash"] != dataset_hash:
        raise CheckpointError(f"{path}: checkpoint was trained on dataset {meta['dataset_hash']}, "
                              f"this run uses {dataset_hash}")


def trained_state(model) -> dict:
    """The weights a checkpoint keeps: everything for PilotNet, the head alone for a transfer model."""
    state = model.head.state_dict() if is_transfer(model) else model.state_dict()
    prefix = "head." if is_transfer(model) else ""
    return {prefix + k: v.detach().cpu() for k, v in state.items()}


def load_trained_state(model, state: dict, path="checkpoint") -> None:
    """Put :func:`trained_state` back (strict: every key and shape must match)."""
    try:
        if is_transfer(model):
            model.head.load_state_dict({k[len("head."):]: v for k, v in state.items() if k.startswith("head.")})
        else:
            model.load_state_dict(state)
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not fit a {model_kind(model)} with {model.config}: "
                              f"{str(exc).splitlines()[0]}") from None


def model_from_checkpoint(obj: dict, path="checkpoint"):
    """Build the model described by a loaded checkpoint: its trained weights, and for a transfer
    model the frozen backbone rebuilt from the weights it was trained with."""
    meta = obj["meta"]
    try:
        model = build_model(meta["model_kind"], **meta["model_config"])
    except ModelError as exc:
        raise CheckpointError(f"{path}: {exc}") from None
    if is_transfer(model):
        if not isinstance(meta.get("backbone_weights"), dict):
            raise CheckpointError(f"{path}: a {meta['model_kind']} checkpoint without backbone_weights "
                                  "(which ImageNet file its frozen layers came from)")
        try:
            restore_backbone(model, meta["backbone_weights"])
        except WeightsError as exc:
            raise CheckpointError(f"{path}: {exc}") from None
    load_trained_state(model, obj["state_dict"], path)
    return model


def load_model(path: str | os.PathLike, device="cpu", model_kind: str | None = None,
               preprocess: dict | None = None):
    """``(model, meta)`` ready for inference (eval mode, on ``device``); used by the model driver.

    ``meta["preprocess"]`` is the pre-processing dict to feed ``PreprocessConfig.from_dict``.
    """
    obj = load_checkpoint(path)
    check_compatible(obj["meta"], path, model_kind=model_kind, preprocess=preprocess)
    model = model_from_checkpoint(obj, path)
    return model.to(device).eval(), obj["meta"]
