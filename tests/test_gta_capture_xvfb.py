"""A real mss capture of a real X11 window under Xvfb: a pygame window shows a known image, the
capture of its region must return exactly those pixels. Never skipped in CI (CI=true): without
Xvfb there it fails; locally it skips when Xvfb is missing (apt-get install xvfb)."""
import os

import numpy as np
import pytest

from e2e_course.drive.backends.gta import GTABackend, GTAConfig, GTAHooks
from e2e_course.drive.drivers.base import ConstantDriver
from e2e_course.gta.capture import CaptureError, ScreenCapture
from e2e_course.gta.vpad import MemoryVirtualPad, SafePad
from e2e_course.gta.xvfb import VirtualScreen, xvfb_path
from e2e_course.drive.loop import run_episode

WINDOW_POS, WINDOW_SIZE = (100, 50), (320, 240)      # (x, y), (width, height)


def known_image(width=WINDOW_SIZE[0], height=WINDOW_SIZE[1]) -> np.ndarray:
    y, x = np.mgrid[0:height, 0:width]
    img = np.stack([(x * 255) // (width - 1), (y * 255) // (height - 1), ((x // 40 + y // 40) % 2) * 200 + 30], -1)
    img[:height // 2, :width // 2] = (250, 20, 20)                  # a solid red quadrant
    return img.astype(np.uint8)


@pytest.fixture(scope="module")
def screen():
    """A private Xvfb server (free display number) with one window showing known_image()."""
    if xvfb_path() is None:
        if os.environ.get("CI"):
            pytest.fail("CI is set but Xvfb is not installed: .ci/run must `apt-get install -y xvfb`")
        pytest.skip("Xvfb not installed (apt-get install -y xvfb)")
    with VirtualScreen(1024, 768) as scr:
        scr.show(known_image(), WINDOW_POS)
        yield scr


@pytest.fixture(scope="module")
def display(screen):
    return screen.display


@pytest.fixture(scope="module")
def window(screen):
    return known_image()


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
    with pytest.raises(CaptureError, match=r"region \(--region\) left=1000 top=700 width=100 height=100 reaches "
                                           r"outside the screen \(1024x768 at \(0, 0\)\)"):
        ScreenCapture(region=(1000, 700, 100, 100), display=display)             # off the 1024x768 screen
    with pytest.raises(CaptureError, match=r"window 'Moved' left=-20 .* reaches outside the screen"):
        ScreenCapture(window="Moved", locate=lambda title: (-20, 10, 320, 240), display=display)
    with pytest.raises(CaptureError, match="give region=.*window=.*or both"):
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

    with GTABackend(GTAConfig(fps=30, resize=(160, 120), wait_for_start=False, supervisor_key=None),
                    capture=cap, vpad=SafePad(pad, watchdog=False)) as b:
        summary = run_episode(b, ConstantDriver(5, 10), [Keep()], max_steps=3)
    assert summary.steps == 3 and len(frames) == 4
    import cv2
    expected = cv2.resize(window, (160, 120), interpolation=cv2.INTER_AREA)
    for f in frames:
        np.testing.assert_array_equal(f, expected)
    assert len(b.latencies_ms) == 3


def locate_window(title):
    """Stands in for the Win32 window search: the shown window's client area."""
    return (*WINDOW_POS, *WINDOW_SIZE)


def test_a_region_inside_the_window_grabs_the_window_pixels(display, window):
    with ScreenCapture(region=(10, 20, 160, 120), window="Known", locate=locate_window, display=display) as cap:
        assert cap.region == (WINDOW_POS[0] + 10, WINDOW_POS[1] + 20, 160, 120)
        np.testing.assert_array_equal(cap.grab(), window[20:140, 10:170])
    with pytest.raises(CaptureError, match=r"does not fit window 'Known': its client area is 320x240, smaller than "
                                           r"the region needs \(400x300\)"):
        ScreenCapture(region=(0, 0, 400, 300), window="Known", locate=locate_window, display=display)


def test_recorded_capture_settings_drive_the_same_grab(display, window, tmp_path):
    """record-human stores the grab; drive --backend gta grabs the same pixels at the same size from it."""
    import cv2

    from e2e_course.commands.drive import gta_backend
    from e2e_course.data.dataset import open_dataset
    from e2e_course.drive.drivers.gamepad import GamepadDriver
    from e2e_course.gta.fakes import ScriptedJoystick, pad_frame
    from e2e_course.gta.gamepad import GamepadReader, PadMapping
    from e2e_course.record.human import record_human

    def reader(n):
        js = ScriptedJoystick([pad_frame(0.2, rt=0.5)] * n + [pad_frame(buttons={6})])
        return GamepadReader(PadMapping(), joystick=js, pump=js.advance)

    cap = ScreenCapture(region=(10, 20, 160, 120), window="Known", locate=locate_window, display=display)
    rec = GTABackend(GTAConfig(resize=(80, 60), fps=30, wait_for_start=False), capture=cap)
    record_human(rec, tmp_path / "g", driver=GamepadDriver(reader(3), say=None))
    rec.close()
    ds = open_dataset(tmp_path / "g")
    capture = ds.manifest["settings"]["capture"]
    assert capture == {"window": "Known", "region": [10, 20, 160, 120], "grabbed": [110, 70, 160, 120],
                       "size": [160, 120], "resize": [80, 60], "fps": 30.0}
    meta = {"capture": capture, "frame_shape": list(ds.frame_shape)}
    args = type("Args", (), {"window": None, "region": None, "resize": None, "fps": None})()
    game = gta_backend(args, meta, settings={"wait_for_start": False, "supervisor_key": None, "display": display},
                       vpad=SafePad(MemoryVirtualPad(), watchdog=False), human=reader(50),
                       hooks=GTAHooks(locate=locate_window))
    with game:
        assert game.capture.region == (110, 70, 160, 120) and game.frame_shape == ds.frame_shape
        expected = cv2.resize(window[20:140, 10:170], (80, 60), interpolation=cv2.INTER_AREA)
        np.testing.assert_array_equal(game.observe().frame, expected)
        np.testing.assert_array_equal(ds.frame(0), expected)
