"""Record a person's driving with the pad into a course dataset (notebook 05).

The same closed loop, recorder and format as the scripted expert (notebook 01); only the
driver differs. Works with ``GTABackend`` (manifest ``backend: "gta"``) and with
``HighwayBackend`` (human demonstrations without the game).
"""
from __future__ import annotations

from .loop import run_episode
from .recorder import DatasetRecorder


def record_human(backend, out, driver=None, episodes: int = 1, duration: float | None = None,
                 max_steps: int | None = None, seeds=None, extra: dict | None = None,
                 on_failure: str = "stop"):
    """Drive ``episodes`` episodes with ``driver`` (default: a GamepadDriver) and record them.

    A crash or lane departure (highway-env) ends that episode (``on_failure``); quitting on
    the pad ends the recording. Returns the episode summaries.
    """
    if driver is None:
        from .drivers.gamepad import GamepadDriver
        driver = GamepadDriver()
    recorder = DatasetRecorder(out, backend.frame_shape, backend.name, backend.fps,
                               extra={"label_mode": "human pad", "driver": getattr(driver, "name", "human"),
                                      **(extra or {})})
    summaries = []
    try:
        for i in range(episodes):
            seed = None if seeds is None else seeds[i]
            s = run_episode(backend, driver, [recorder], seed=seed, episode=recorder.next_episode,
                            duration=duration, max_steps=max_steps, on_failure=on_failure)
            summaries.append(s)
            if s.ended_by in ("driver", "backend"):
                break
    finally:
        recorder.close()
        close = getattr(driver, "close", None)
        if close is not None:
            close()
    return summaries
