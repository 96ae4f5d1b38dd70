"""Episode videos with the controls drawn over the frame (notebook 04, ``e2e-course drive --video``).

Each video frame is the camera frame enlarged, labelled with who drives, a steering bar (top),
a throttle/brake bar (right), the speed or the failure, and, for the dashcam, a small labelled
top-down inset of the same instant. ``.gif`` files (Pillow) play inline in any notebook or
browser; ``.mp4`` uses OpenCV's ``mp4v`` codec, which some browsers do not play inline.
"""
from __future__ import annotations

import io
from pathlib import Path

import cv2
import numpy as np

from ..files import atomic_write_bytes
from .loop import Observer


def _text(img, text: str, org, scale: float, colour=(255, 255, 255)) -> None:
    """White text on a dark box, readable over sky, road and grass alike."""
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = org
    cv2.rectangle(img, (x - 2, y - th - 2), (x + tw + 2, y + base), (30, 30, 30), -1)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def overlay(frame: np.ndarray, steering: float, throttle: float, scale: int = 2, text: str = "",
            title: str = "", inset: np.ndarray | None = None, inset_label: str = "top-down") -> np.ndarray:
    """The frame enlarged ``scale`` times with a steering bar (top), a throttle/brake bar (right),
    ``title`` (top left), the controls and ``text`` (bottom) and an optional labelled ``inset``."""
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
    size = 0.4 if scale >= 3 else 0.35
    if inset is not None:
        _paste_inset(img, inset, inset_label, size)
    if title:
        _text(img, title, (4, bar + int(14 * size / 0.4)), size)
    label = f"steer {steering:+5.0f}  thr {throttle:+4.0f}" + (f"  {text}" if text else "")
    _text(img, label, (4, h - 6), size)
    return img


def _paste_inset(img: np.ndarray, inset: np.ndarray, label: str, size: float) -> None:
    """``inset`` scaled to a third of the width, framed and labelled, in the top right corner."""
    h, w = img.shape[:2]
    iw = w // 3
    ih = max(1, int(round(inset.shape[0] * iw / inset.shape[1])))
    small = cv2.resize(inset, (iw, ih), interpolation=cv2.INTER_AREA)
    x0, y0 = w - iw - max(4, h // 18) - 4, max(4, h // 18) + 4
    if y0 + ih >= h:
        return
    img[y0:y0 + ih, x0:x0 + iw] = small
    cv2.rectangle(img, (x0 - 1, y0 - 1), (x0 + iw, y0 + ih), (255, 255, 255), 1)
    _text(img, label, (x0 + 3, y0 + ih - 4), size * 0.8)


class VideoObserver(Observer):
    """Keeps every ``stride``-th frame of an episode with the executed controls drawn on it.

    ``title`` names the driver in every frame; ``inset`` (a callable, e.g. the highway
    backend's ``topdown``) adds a small map of the same instant; ``saliency`` (a callable
    frame -> RGB image the size of the frame) replaces the frame by its saliency overlay.
    """

    def __init__(self, stride: int = 1, scale: int = 2, max_frames: int = 2000, title: str = "",
                 inset=None, saliency=None):
        self.stride, self.scale, self.max_frames = stride, scale, max_frames
        self.title, self.inset, self.saliency = title, inset, saliency
        self.frames: list[np.ndarray] = []
        self._k = 0

    def episode_start(self, summary, obs) -> None:
        self.frames, self._k = [], 0

    def step(self, obs, decision, next_obs) -> None:
        if self._k % self.stride == 0 and len(self.frames) < self.max_frames:
            s = next_obs.status
            flag = "COLLISION" if s.collided else ("OUT OF LANE" if s.out_of_lane else f"{s.speed:4.1f} m/s")
            frame = self.saliency(obs.frame) if self.saliency is not None else obs.frame
            inset = self.inset() if self.inset is not None else None
            self.frames.append(overlay(frame, decision.controls.steering, decision.controls.throttle,
                                       self.scale, flag, self.title, inset))
        self._k += 1


def save_video(frames, path, fps: float = 15.0) -> Path:
    """Write RGB frames to ``path`` (.gif or .mp4), atomically."""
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
