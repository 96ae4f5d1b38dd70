"""Record a person's driving into a course dataset (notebook 05; ``e2e-course record-human``).

The same closed loop, recorder and format as the scripted expert (notebook 01); only the
driver differs: a :class:`~e2e_course.drive.drivers.gamepad.GamepadDriver` (Xbox pad) or a
:class:`~e2e_course.drive.drivers.keyboard.KeyboardDriver`. Works with ``GTABackend`` (manifest
``backend: "gta"``, with how the screen was grabbed in ``settings["capture"]``) and with
``HighwayBackend`` (human demonstrations without the game). The person tags the frames with
the paper's strategies (pad buttons, keys 1/2/3), so :func:`recorded_mix`, the balance
report and ``propose_mix`` work on human data as on the expert's.

:class:`TakeoverRecorder` records only the frames where a person took over from the model
(``e2e-course drive --record-takeovers DIR``, human-gated DAgger).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.dataset import MANIFEST, PAPER_STRATEGIES, SHARD_DIR, DatasetError, read_manifest
from ..drive.drivers.gamepad import GamepadDriver
from ..drive.drivers.keyboard import STRATEGY_KEYS
from ..drive.loop import Observer, run_episode
from .folder import remove_lock_files
from .recorder import DatasetRecorder


def driver_settings(driver) -> dict:
    """Manifest settings that say who drove: the driver, that labels are a person's, and the tag keys."""
    name = getattr(driver, "name", "human")
    settings = {"driver": name, "labels": "human",
                "label_mode": {"gamepad": "human pad", "keyboard": "human keyboard"}.get(name, f"human {name}")}
    reader = getattr(driver, "reader", None)
    if reader is not None:
        settings["pad_api"] = getattr(reader, "api", None)
        settings["strategy_tags"] = reader.mapping.tag_legend()
    elif name == "keyboard":
        settings["strategy_tags"] = ", ".join(f"{k} {v}" for k, v in STRATEGY_KEYS.items())
    return settings


def backend_settings(backend) -> dict:
    """Manifest settings of the world: the camera view (highway-env) or the screen grab (GTA V)."""
    if hasattr(backend, "capture_settings"):
        return {"capture": backend.capture_settings()}
    view = getattr(backend, "view", None)
    return {"view": view} if view is not None else {}


def check_folder(out, backend, settings: dict | None = None) -> None:
    """Refuse, before anything is recorded, a dataset folder that holds another kind of recording;
    the message names the setting to change (``--backend``, ``--view``, ``--resize``)."""
    root = Path(out)
    if not (root / MANIFEST).is_file():
        return
    m = read_manifest(root)
    old = m.get("settings", {})
    if m["backend"] != backend.name:
        raise DatasetError(f"{root}: holds a {m['backend']!r} recording, this one is {backend.name!r} (--backend); "
                           "choose another --out (nothing was recorded)")
    view = (settings or {}).get("view")
    if view is not None and old.get("view") not in (None, view):
        raise DatasetError(f"{root}: was recorded with --view {old['view']}, this recording uses --view {view}; "
                           f"pass --view {old['view']} or choose another --out (nothing was recorded)")
    have, make = tuple(m["frame_shape"]), tuple(backend.frame_shape)
    if have != make:
        hint = f"pass --resize {have[1]}x{have[0]}" if backend.name == "gta" else "record with the same settings"
        raise DatasetError(f"{root}: holds frames of {have[1]}x{have[0]} (width x height), this recording makes "
                           f"{make[1]}x{make[0]}; {hint} or choose another --out (nothing was recorded)")


def record_human(backend, out, driver=None, episodes: int = 1, duration: float | None = None,
                 seeds=None, extra: dict | None = None, on_failure: str = "stop"):
    """Drive ``episodes`` episodes with ``driver`` (default: a GamepadDriver) and record them.

    A crash or lane departure (highway-env) ends that episode (``on_failure``); quitting
    (pad button, Esc) ends the recording. The manifest's settings say which driver, that the
    labels are human, the tag keys, and the view or screen grab. Returns the episode summaries.
    """
    if driver is None:
        driver = GamepadDriver()
    settings = {**driver_settings(driver), **backend_settings(backend), **(extra or {})}
    try:
        check_folder(out, backend, settings)
        recorder = DatasetRecorder(out, backend.frame_shape, backend.name, backend.fps, extra=settings)
    except Exception:
        _close(driver)
        raise
    summaries = []
    try:
        for i in range(episodes):
            seed = None if seeds is None else seeds[i]
            s = run_episode(backend, driver, [recorder], seed=seed, episode=recorder.next_episode,
                            duration=duration, on_failure=on_failure)
            summaries.append(s)
            if s.ended_by in ("driver", "backend"):
                break
    finally:
        recorder.close()
        _close(driver)
        remove_if_empty(out)
    return summaries


def _close(driver) -> None:
    close = getattr(driver, "close", None)
    if close is not None:
        close()


def remove_if_empty(out) -> None:
    """A recording that stored no frame leaves no folder behind (only empty folders are removed),
    so the same ``--out`` can be used again."""
    root = Path(out)
    if (root / MANIFEST).exists():
        return
    remove_lock_files(root)
    for d in (root / SHARD_DIR, root):
        try:
            d.rmdir()
        except OSError:
            return


def recorded_mix(ds) -> dict[str, float]:
    """Percent of the tagged frames per paper strategy (``lane_center``, ``recovery``, ``braking``),
    the ``mix`` that :func:`e2e_course.evaluation.metrics.propose_mix` takes; untagged (``human``) frames
    are left out. Raises if nothing was tagged."""
    names = np.asarray(ds.strategies)
    counts = {k: int((names == k).sum()) for k in PAPER_STRATEGIES}
    total = sum(counts.values())
    if total == 0:
        raise DatasetError(f"{ds.root}: no frame is tagged with a strategy ({', '.join(PAPER_STRATEGIES)}); "
                           "tag while recording (pad: A/X/B, keyboard: 1/2/3)")
    return {k: 100.0 * n / total for k, n in counts.items()}


class TakeoverRecorder(Observer):
    """Observer that writes only the steps a person drove (strategy ``"takeover"``) to a dataset.

    ``out`` may be a new folder or the model's own training dataset (then the takeover frames
    are appended to it as new episodes, ready to retrain on); settings go under
    ``settings["takeovers"]`` so an existing dataset keeps its own. An episode without a
    takeover adds nothing to the dataset.
    """

    def __init__(self, out, backend, settings: dict | None = None):
        root = Path(out)
        existing = (root / MANIFEST).is_file()
        extra = {"takeovers": dict(settings or {})}
        if not existing:
            extra.update({"driver": "supervised", "labels": "human", "label_mode": "human takeover",
                          **backend_settings(backend)})
        check_folder(root, backend, backend_settings(backend))
        self.recorder = DatasetRecorder(root, backend.frame_shape, backend.name, backend.fps, extra=extra)
        self._summary, self._started, self._step = None, False, 0
        self.frames = 0

    @property
    def next_episode(self) -> int:
        return self.recorder.next_episode

    def episode_start(self, summary, obs) -> None:
        self._summary, self._started, self._step = summary, False, 0

    def step(self, obs, decision, next_obs) -> None:
        if decision.strategy == "takeover":
            if not self._started:
                self.recorder.episode_start(self._summary, obs)
                self._started = True
            self.recorder.record(obs.frame, decision.target, obs.status, "takeover", decision.controls,
                                 step=self._step)
            self.frames += 1
        self._step += 1

    def episode_end(self, summary) -> None:
        if self._started:
            self.recorder.episode_end(summary)

    def close(self) -> None:
        self.recorder.close()
        remove_if_empty(self.recorder.root)
