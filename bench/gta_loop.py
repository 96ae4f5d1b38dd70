"""GTA V loop figures measured on Linux under Xvfb (notebook 05).

1. Capture FPS of an 800x600 screen region with mss (the default on every system), raw grab
   vs grab + BGRA->RGB copy (what ScreenCapture returns).
2. End-to-end latency of the model loop, from the grab of a frame to the virtual pad output of
   the controls computed from it: GTABackend(real ScreenCapture) -> preprocess -> PilotNet ->
   SafePad(MemoryVirtualPad). The real vgamepad/ViGEmBus call is not included (Windows only).

    python bench/gta_loop.py [--grabs 300] [--steps 200] [--threads 1]

Needs Xvfb (apt-get install -y xvfb); starts its own server on a free display.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

W, H = 800, 600


def test_image() -> np.ndarray:
    y, x = np.mgrid[0:H, 0:W]
    img = np.stack([x % 256, y % 256, (x + y) % 256], -1).astype(np.uint8)
    img[: H * 2 // 5] = (120, 170, 230)                      # "sky", cropped by the gta pre-processing
    return img


def pct(values, q):
    return float(np.percentile(np.asarray(values), q))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grabs", type=int, default=300)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the game needs the rest)")
    args = ap.parse_args()

    import torch

    from e2e_course.drive.backends.gta import GTABackend, GTAConfig
    from e2e_course.controls import Controls
    from e2e_course.drive.drivers.base import Driver, DriverOutput
    from e2e_course.gta.capture import ScreenCapture
    from e2e_course.gta.vpad import MemoryVirtualPad, SafePad
    from e2e_course.gta.xvfb import VirtualScreen, xvfb_path
    from e2e_course.drive.loop import run_episode
    from e2e_course.learn.models import PilotNet
    from e2e_course.data.preprocess import default_config, preprocess

    torch.set_num_threads(args.threads)
    if xvfb_path() is None:
        sys.exit("bench/gta_loop.py needs Xvfb: apt-get install -y xvfb")
    with VirtualScreen(1024, 768) as screen:
        screen.show(test_image(), (0, 0))
        cap = ScreenCapture(region=(0, 0, W, H), display=screen.display, backend="mss")
        frame = cap.grab()
        assert frame.shape == (H, W, 3) and frame[0, 0].tolist() == [120, 170, 230], "window not captured"
        mon = {"left": 0, "top": 0, "width": W, "height": H}
        t = time.perf_counter()
        for _ in range(args.grabs):
            cap._sct.grab(mon)
        raw = args.grabs / (time.perf_counter() - t)
        t = time.perf_counter()
        for _ in range(args.grabs):
            cap.grab()
        rgb = args.grabs / (time.perf_counter() - t)
        t = time.perf_counter()
        for _ in range(args.grabs):       # the alternative ScreenCapture does not use
            shot = cap._sct.grab(mon)
            np.ascontiguousarray(np.frombuffer(shot.raw, np.uint8).reshape(H, W, 4)[:, :, 2::-1])
        strided = args.grabs / (time.perf_counter() - t)

        model = PilotNet().eval()
        config = default_config((H, W, 3), "screen")
        stages = {"preprocess": [], "model": []}

        class PilotNetDriver(Driver):
            """Paper inference: same pre-processing, steering x 1.5, throttle capped at 60 %."""

            def act(self, obs):
                t0 = time.perf_counter()
                x = preprocess(obs.frame, config)[None]
                t1 = time.perf_counter()
                with torch.inference_mode():
                    s, th = model(x)[0].tolist()
                stages["preprocess"].append((t1 - t0) * 1e3)
                stages["model"].append((time.perf_counter() - t1) * 1e3)
                return DriverOutput(Controls.from_normalized(1.5 * s, min(th, 0.6), clip=True), strategy="model")

        pad = MemoryVirtualPad()
        backend = GTABackend(GTAConfig(fps=1000.0, wait_for_start=False, supervisor_key=None), capture=cap,
                             vpad=SafePad(pad))
        with backend:
            run_episode(backend, PilotNetDriver(), max_steps=args.steps + 10)
            lat = backend.latencies_ms[10:]        # drop warm-up steps
        pre, mod = stages["preprocess"][10:], stages["model"][10:]
        loop_fps = 1000.0 / float(np.mean(np.diff([t for t, _ in pad.sent[11:]])) * 1000.0)
        assert not backend.pad.stops[:-1], f"watchdog fired: {backend.pad.stops}"

    grab_ms = 1000.0 / rgb
    rows = [("capture 800x600, mss raw grab", f"{raw:8.1f} FPS", f"{1000 / raw:6.2f} ms", ""),
            ("capture 800x600, ScreenCapture.grab (RGB)", f"{rgb:8.1f} FPS", f"{grab_ms:6.2f} ms",
             f"cv2 BGRA->RGB costs x{raw / rgb:.2f} over raw"),
            ("  same with a numpy strided BGRA->RGB copy", f"{strided:8.1f} FPS", f"{1000 / strided:6.2f} ms",
             f"x{rgb / strided:.1f} slower than cv2"),
            ("preprocess (crop 40% sky, 200x66 YUV)", "", f"{pct(pre, 50):6.2f} ms", f"p95 {pct(pre, 95):.2f} ms"),
            (f"PilotNet forward, batch 1, {args.threads} thread(s)", "", f"{pct(mod, 50):6.2f} ms",
             f"p95 {pct(mod, 95):.2f} ms"),
            ("capture -> virtual pad output (end to end)", "", f"{pct(lat, 50):6.2f} ms",
             f"p95 {pct(lat, 95):.2f} ms"),
            ("loop rate, unpaced (grab + model + output)", f"{loop_fps:8.1f} FPS", "",
             f"x{loop_fps / 10:.1f} the paper's 10 FPS")]
    print(f"GTA loop on {os.cpu_count()} CPU(s), Xvfb 24-bit, {args.grabs} grabs, {args.steps} loop steps")
    print(f"{'measure':46s} {'rate':>12s} {'median':>9s}  notes")
    for r in rows:
        print(f"{r[0]:46s} {r[1]:>12s} {r[2]:>9s}  {r[3]}")
    print(f"watchdog limit 500 ms: the p95 end-to-end latency uses {pct(lat, 95) / 500 * 100:.1f} % of it")


if __name__ == "__main__":
    main()
