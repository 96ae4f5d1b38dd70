"""A real mss capture of a real X11 window under Xvfb: a pygame window shows a known image, the
capture of its region must return exactly those pixels. Never skipped in CI (CI=true): without
Xvfb there it fails; locally it skips when Xvfb is missing (apt-get install xvfb)."""
import os
import select
import shutil
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from e2e_course.backends.gta import GTABackend
from e2e_course.drivers.base import ConstantDriver
from e2e_course.gta.capture import CaptureError, ScreenCapture
from e2e_course.gta.vpad import MemoryVirtualPad, SafePad
from e2e_course.loop import run_episode

WINDOW_POS, WINDOW_SIZE = (100, 50), (320, 240)      # (x, y), (width, height)

SHOW = textwrap.dedent("""
    import os, sys, time
    import numpy as np
    import pygame
    img = np.load(sys.argv[1])
    pygame.display.init()
    screen = pygame.display.set_mode((img.shape[1], img.shape[0]))
    pygame.surfarray.blit_array(screen, img.swapaxes(0, 1))
    pygame.display.flip()
    print("ready", flush=True)
    while sys.stdin.readline():
        pass
""")


def known_image(width=WINDOW_SIZE[0], height=WINDOW_SIZE[1]) -> np.ndarray:
    y, x = np.mgrid[0:height, 0:width]
    img = np.stack([(x * 255) // (width - 1), (y * 255) // (height - 1), ((x // 40 + y // 40) % 2) * 200 + 30], -1)
    img[:height // 2, :width // 2] = (250, 20, 20)                  # a solid red quadrant
    return img.astype(np.uint8)


def xvfb_path() -> str:
    exe = shutil.which("Xvfb")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("CI is set but Xvfb is not installed: .ci/run must `apt-get install -y xvfb`")
        pytest.skip("Xvfb not installed (apt-get install -y xvfb)")
    return exe


@pytest.fixture(scope="module")
def display():
    """A private Xvfb server on a free display number (Xvfb picks it: -displayfd)."""
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen([xvfb_path(), "-displayfd", str(write_fd), "-screen", "0", "1024x768x24",
                             "-nolisten", "tcp"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_fd)
    try:
        got = b""       # the number, then a newline; read_fd stays open (Xvfb dies if it cannot write)
        while not got.endswith(b"\n") and select.select([read_fd], [], [], 20)[0]:
            got += os.read(read_fd, 16)
        number = got.decode().strip()
        if not number:
            pytest.fail("Xvfb did not report a display number within 20 s")
        yield f":{number}"
    finally:
        os.close(read_fd)
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.fixture(scope="module")
def window(display, tmp_path_factory):
    """A pygame window at WINDOW_POS showing known_image(); yields the image."""
    img = known_image()
    path = tmp_path_factory.mktemp("img") / "known.npy"
    np.save(path, img)
    env = dict(os.environ, DISPLAY=display, SDL_VIDEO_WINDOW_POS="%d,%d" % WINDOW_POS,
               PYGAME_HIDE_SUPPORT_PROMPT="1")
    env.pop("SDL_VIDEODRIVER", None)
    proc = subprocess.Popen([sys.executable, "-c", SHOW, str(path)], env=env, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 30)
        if not ready or proc.stdout.readline().strip() != "ready":
            pytest.fail("the pygame window did not come up under Xvfb")
        _wait_until_shown(display, img)
        yield img
    finally:
        proc.stdin.close()
        proc.terminate()
        proc.wait(timeout=10)


def _wait_until_shown(display, img, tries=100):
    """The X server may paint a moment after flip(): poll (readiness, not a timed assertion)."""
    with ScreenCapture(region=(*WINDOW_POS, *WINDOW_SIZE), display=display, backend="mss") as cap:
        for _ in range(tries):
            if np.array_equal(cap.grab(), img):
                return
            time.sleep(0.1)


def test_capture_region_returns_the_window_pixels(display, window):
    with ScreenCapture(region=(*WINDOW_POS, *WINDOW_SIZE), display=display) as cap:
        assert cap.backend == "mss"            # dxcam only on Windows
        frames = [cap.grab() for _ in range(5)]
        assert cap.fps > 0
    frame = frames[-1]
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.flags.c_contiguous
    np.testing.assert_array_equal(frame, window)             # RGB order, every pixel
    assert tuple(frame[10, 10]) == (250, 20, 20)              # the red quadrant: R first, not BGR


def test_capture_sub_region_and_surroundings(display, window):
    with ScreenCapture(region=(WINDOW_POS[0] + 200, WINDOW_POS[1] + 100, 80, 60), display=display) as cap:
        np.testing.assert_array_equal(cap.grab(), window[100:160, 200:280])
    # a region straddling the window's left edge: the root window outside it is black in Xvfb
    with ScreenCapture(region=(WINDOW_POS[0] - 10, WINDOW_POS[1], 20, 20), display=display) as cap:
        edge = cap.grab()
    assert (edge[:, :10] == 0).all()
    np.testing.assert_array_equal(edge[:, 10:], window[:20, :10])


def test_capture_errors_are_clear(display):
    with ScreenCapture(region=(1000, 700, 100, 100), display=display) as cap:     # off the 1024x768 screen
        with pytest.raises(CaptureError, match="could not grab region left=1000"):
            cap.grab()
    with pytest.raises(CaptureError, match="exactly one"):
        ScreenCapture()
    with pytest.raises(CaptureError, match="cannot open the screen"):
        ScreenCapture(region=(0, 0, 10, 10), display=":4093")


def test_gta_backend_over_a_real_screen(display, window):
    pad = MemoryVirtualPad()
    cap = ScreenCapture(region=(*WINDOW_POS, *WINDOW_SIZE), display=display)
    frames = []

    class Keep:
        def episode_start(self, summary, obs):
            frames.append(obs.frame)

        def step(self, obs, decision, next_obs):
            frames.append(next_obs.frame)

        def episode_end(self, summary):
            pass

    with GTABackend(capture=cap, vpad=SafePad(pad, watchdog=False), fps=30, resize=(160, 120),
                    wait_for_start=False, supervisor_key=None) as b:
        summary = run_episode(b, ConstantDriver(5, 10), [Keep()], max_steps=3)
    assert summary.steps == 3 and len(frames) == 4
    import cv2
    expected = cv2.resize(window, (160, 120), interpolation=cv2.INTER_AREA)
    for f in frames:
        np.testing.assert_array_equal(f, expected)
    assert len(b.latencies_ms) == 3
