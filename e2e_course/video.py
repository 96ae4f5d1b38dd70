"""Episode videos with the controls drawn over the frame (notebook 04, ``e2e-course drive --video``).

``.gif`` files (Pillow, plays inline in any notebook or browser) or ``.mp4`` (OpenCV's
``mp4v``; this machine's OpenCV has no H.264 encoder, so browsers may not play it inline).
"""
from __future__ import annotations

import io
from pathlib import Path

import cv2
import numpy as np

from .loop import Observer


def overlay(frame: np.ndarray, steering: float, throttle: float, scale: int = 2, text: str = "") -> np.ndarray:
    """The frame enlarged ``scale`` times with a steering bar (top) and a throttle/brake bar (right)."""
    img = cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    h, w = img.shape[:2]
    cx, bar = w // 2, max(4, h // 18)
    cv2.rectangle(img, (0, 0), (w - 1, bar), (40, 40, 40), -1)
    x = int(cx + steering / 100.0 * (w // 2 - 1))
    cv2.rectangle(img, (min(cx, x), 0), (max(cx, x), bar), (255, 200, 0), -1)
    cv2.line(img, (cx, 0), (cx, bar), (255, 255, 255), 1)
    bx, mid = w - bar - 1, h // 2
    cv2.rectangle(img, (bx, bar + 1), (w - 1, h - 1), (40, 40, 40), -1)
    y = int(mid - throttle / 60.0 * (h // 2 - bar - 2))
    colour = (0, 200, 0) if throttle >= 0 else (230, 30, 30)
    cv2.rectangle(img, (bx, min(mid, y)), (w - 1, max(mid, y)), colour, -1)
    label = f"steer {steering:+5.0f}  thr {throttle:+4.0f}" + (f"  {text}" if text else "")
    cv2.putText(img, label, (4, h - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.35 * scale / 2 + 0.05, (255, 255, 255), 1,
                cv2.LINE_AA)
    return img


class VideoObserver(Observer):
    """Keeps every ``stride``-th frame of an episode with the executed controls drawn on it."""

    def __init__(self, stride: int = 1, scale: int = 2, max_frames: int = 2000):
        self.stride, self.scale, self.max_frames = stride, scale, max_frames
        self.frames: list[np.ndarray] = []
        self._k = 0

    def episode_start(self, summary, obs) -> None:
        self.frames, self._k = [], 0

    def step(self, obs, decision, next_obs) -> None:
        if self._k % self.stride == 0 and len(self.frames) < self.max_frames:
            s = next_obs.status
            flag = "COLLISION" if s.collided else ("OUT OF LANE" if s.out_of_lane else f"{s.speed:4.1f} m/s")
            self.frames.append(overlay(obs.frame, decision.controls.steering, decision.controls.throttle,
                                       self.scale, flag))
        self._k += 1


def save_video(frames, path, fps: float = 15.0) -> Path:
    """Write RGB frames to ``path`` (.gif or .mp4), atomically."""
    from .files import atomic_write_bytes
    path = Path(path)
    if not frames:
        raise ValueError("no frames to write")
    if path.suffix.lower() == ".gif":
        atomic_write_bytes(path, lambda f: f.write(gif_bytes(frames, fps)))
    elif path.suffix.lower() in (".mp4", ".avi"):
        h, w = frames[0].shape[:2]
        tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*("mp4v" if path.suffix.lower() == ".mp4" else "MJPG")),
                                 fps, (w, h))
        if not writer.isOpened():
            raise RuntimeError(f"{path}: OpenCV cannot write this video format here; use a .gif path")
        for f in frames:
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        writer.release()
        tmp.replace(path)
    else:
        raise ValueError(f"{path}: video must end in .gif or .mp4")
    return path


def gif_bytes(frames, fps: float = 15.0) -> bytes:
    from PIL import Image
    images = [Image.fromarray(f) for f in frames]
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return buf.getvalue()
