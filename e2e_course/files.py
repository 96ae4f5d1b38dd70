"""Writing files so that a crash never leaves half a file behind (used by every stage).

Everything the course writes (dataset shards, manifests, checkpoints, histories, reports,
feature caches) goes to a temp file beside the target, is fsynced, then renamed over it:
readers see the old file or the new one, never a torn one. Taught in notebook 01.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np


def fsync_dir(path: Path) -> None:
    """Make the renames inside ``path`` durable (a no-op where folders cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path, writer, sync_dir: bool = True) -> None:
    """Write via ``writer(fileobj)`` to a temp file beside ``path``, fsync, then rename
    (``sync_dir=False`` leaves the folder's fsync to the caller, once for several files)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            writer(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    if sync_dir:
        fsync_dir(path.parent)


class _Writes:
    """A file seen only through ``write``: numpy then writes in chunks through it, so a full disk
    raises the file's own ``OSError`` (with its errno) instead of numpy's short-write message."""

    def __init__(self, f):
        self.write = f.write


def atomic_save_npy(path, array: np.ndarray, sync_dir: bool = True) -> None:
    """``np.save`` (never pickled) through :func:`atomic_write_bytes`."""
    atomic_write_bytes(path, lambda f: np.save(_Writes(f), array, allow_pickle=False), sync_dir)


def atomic_write_json(path, obj) -> None:
    atomic_write_bytes(path, lambda f: f.write(json.dumps(obj, indent=1).encode()))


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, lambda f: f.write(text.encode()))


def course_root(start=None) -> Path:
    """The folder that holds the course's ``notebooks/`` (the clone's top), else the current folder."""
    here = Path(start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        if (folder / "notebooks").is_dir() and (folder / "pyproject.toml").is_file():
            return folder
    return here


def shown(path) -> str:
    """A path as a notebook prints it: relative to the course's top, never the machine's absolute path."""
    path, root = Path(path).resolve(), course_root()
    try:
        return str(path.relative_to(root))
    except ValueError:
        return path.name


@lru_cache(maxsize=8)
def _sha256_cached(path: str, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def file_sha256(path) -> str:
    """sha256 of a file (remembered while its size and modification time stay the same)."""
    st = os.stat(path)
    return _sha256_cached(str(Path(path).resolve()), st.st_size, st.st_mtime_ns)


def read_state_dict(path, error=ValueError) -> dict:
    """A state_dict file, read with ``torch.load(weights_only=True)``; ``error`` (the caller's
    error class) names the path when the file is missing, unreadable or not a dict of tensors."""
    import torch
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: weights file not found")
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        first = (str(exc).split(". ")[0].splitlines() or [""])[0]
        raise error(f"{path}: cannot read weights ({type(exc).__name__}: {first})") from None
    if not isinstance(raw, dict) or not all(isinstance(v, torch.Tensor) for v in raw.values()):
        raise error(f"{path}: not a state_dict (expected a dict of tensors, got {type(raw).__name__})")
    return raw
