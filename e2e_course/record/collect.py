"""Record an expert dataset on the highway backend (``e2e-course collect``; notebook 01).

``collect(out, config)`` takes the folder's writer lock, tidies what a crash left, works out
what is still to record (resuming what ``out`` holds) and records it in this process or in
``config.workers`` worker processes (:mod:`e2e_course.record.workers`). One layout serves both:
one ``manifest.json`` over the shards of every writer, so a folder recorded with one worker
resumes with two and the reverse.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..data.dataset import MANIFEST, DatasetError, dataset_view, frame_encoding, read_manifest, verify_totals
from .config import CollectConfig
from .expert import Share
from .folder import WRITE_ERRORS, WriterLock, prepare_folder, tidy, write_failure
from .recorder import merge_leftover_chunks
from .workers import record_here, record_in_workers


@dataclass
class CollectResult:
    out: str
    frames: int
    new_frames: int
    episodes: int
    collisions: int
    lane_departures: int
    per_strategy: dict


def collect(out, config: CollectConfig | None = None) -> CollectResult:
    """Drive the scripted expert until ``out`` holds ``config.frames`` frames (resuming what is
    there); ``config`` defaults to the active preset's :meth:`CollectConfig.from_preset`.

    SIGINT (Ctrl-C) and SIGTERM stop every process after its current frame, with what it recorded
    written, and raise :class:`~e2e_course.record.workers.RecordingInterrupted`.
    """
    config = config or CollectConfig.from_preset()
    root = Path(out)
    refuse_old_layout(root)
    prepare_folder(root, (config.frames - frames_in(root)) * config.frame_bytes())
    lock = WriterLock(root)
    try:
        try:
            manifest = open_for_writing(root, config)
        except OSError as exc:            # merging a crash's leftover chunks on a full or read-only disk
            if exc.errno not in WRITE_ERRORS:
                raise
            raise write_failure(root, exc, (config.frames - frames_in(root)) * config.frame_bytes(),
                                frames_in(root)) from None
        have = manifest["counts"]["frames"] if manifest else 0
        shares = plan(manifest, config)
        if len(shares) == 1:
            record_here(root, config, shares[0], have)
        elif shares:
            record_in_workers(root, config, shares, have)
    finally:
        lock.release()
    return result(root, have)


def refuse_old_layout(root: Path) -> None:
    """A dataset in worker folders (``collect --workers`` before 0.10) reads as before but is not resumed."""
    path = root / MANIFEST
    if path.is_file():
        try:
            old = "parts" in json.loads(path.read_text())
        except (OSError, ValueError):
            return
        if old:
            raise DatasetError(f"{root}: holds a dataset in worker folders from an earlier version of the course; "
                               "it reads as before (open_dataset, train --data) but collect does not add to it; "
                               "choose another --out")


def frames_in(root: Path) -> int:
    """The frames the dataset at ``root`` says it holds (0 for none, or a manifest that cannot be read)."""
    try:
        return int(json.loads((root / MANIFEST).read_text())["counts"]["frames"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def open_for_writing(root: Path, config: CollectConfig) -> dict | None:
    """The dataset's manifest checked against ``config`` (view, frame encoding) and tidied (temp
    files, unlisted shards, leftover chunks merged), or None for a new dataset."""
    if (root / MANIFEST).exists():
        m = read_manifest(root)
        if m["backend"] != "highway":
            raise DatasetError(f"{root / MANIFEST}: existing dataset is from backend {m['backend']!r}, "
                               "not 'highway'; choose another --out")
        if m.get("settings", {}).get("view") not in (None, config.view):
            raise DatasetError(f"{root / MANIFEST}: existing dataset was recorded with view {dataset_view(m)!r}, "
                               f"this recording uses {config.view!r}; choose another --out")
        if config.frame_encoding not in (None, frame_encoding(m)):
            raise DatasetError(f"{root}: holds {frame_encoding(m)} frames, this recording asks for "
                               f"{config.frame_encoding}; choose another --out")
    return tidy_dataset(root)


def tidy_dataset(root: Path) -> dict | None:
    """Verify the totals of the dataset at ``root`` and tidy it for a new recording: temp files and
    unlisted shards removed, leftover chunks merged (the caller holds the writer lock)."""
    if not (root / MANIFEST).exists():
        tidy(root)
        return None
    manifest = read_manifest(root)
    verify_totals(root, manifest)
    tidy(root, manifest)
    merge_leftover_chunks(root, manifest)
    return manifest


def plan(manifest: dict | None, config: CollectConfig) -> list[Share]:
    """The shares of what is still to record: worker ``k`` of ``N`` gets episodes and seeds
    ``k, k + N, ...`` after those recorded, and an even part of the frames."""
    manifest = manifest or {"counts": {"frames": 0, "per_strategy": {}}, "episodes": [], "seeds": []}
    todo = config.frames - manifest["counts"]["frames"]
    if todo <= 0:
        return []
    episodes, seeds = manifest["episodes"], manifest["seeds"]
    first_episode = max(e["episode"] for e in episodes) + 1 if episodes else 0
    first_seed = max(config.seed, max(seeds) + 1) if seeds else config.seed
    n = min(config.workers, todo)
    return [Share(first_episode + k, first_seed + k, todo // n + (1 if k < todo % n else 0), n,
                  dict(manifest["counts"]["per_strategy"])) for k in range(n)]


def result(root: Path, before: int) -> CollectResult:
    m = read_manifest(root)
    return CollectResult(str(root), m["counts"]["frames"], m["counts"]["frames"] - before, len(m["episodes"]),
                         m["collisions"], m["unintended_lane_departures"], dict(m["counts"]["per_strategy"]))
