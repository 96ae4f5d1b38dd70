"""The model drives the game at the size it learned: the recording's capture settings go through
training into the checkpoint, and ``drive --backend gta`` grabs and resizes the same way unless told
otherwise (fakes here; the real screen in tests/test_gta_capture_xvfb.py)."""
from types import SimpleNamespace

import pytest

from e2e_course.drive.backends.gta import GTABackend, GTAConfig, GTAHooks, check_resize
from e2e_course.commands.drive import capture_size_note, gta_backend, gta_capture_options
from e2e_course.data.dataset import open_dataset
from e2e_course.drive.drivers.gamepad import GamepadDriver
from e2e_course.drive.drivers.model import ModelDriver, ModelMismatchError
from e2e_course.gta.capture import CaptureError, place_region
from e2e_course.gta.fakes import ScriptedJoystick, SyntheticCapture, pad_frame
from e2e_course.gta.gamepad import GamepadReader, PadMapping
from e2e_course.gta.vpad import MemoryVirtualPad, SafePad
from e2e_course.drive.loop import run_episode
from e2e_course.record.human import record_human

RECORDED = {"window": "Grand Theft Auto V", "region": [0, 240, 701, 141], "grabbed": [8, 271, 701, 141],
            "size": [701, 141], "resize": [320, 64], "fps": 8.0}


def cli(**kw):
    base = {"window": None, "region": None, "resize": None, "fps": None}
    return SimpleNamespace(**{**base, **kw})


def idle_pad(n=200):
    js = ScriptedJoystick([pad_frame()] * n)
    return GamepadReader(PadMapping(), joystick=js, pump=js.advance)


def test_drive_takes_the_capture_from_the_checkpoint_by_default():
    meta = {"capture": RECORDED, "frame_shape": [64, 320, 3]}
    assert gta_capture_options(meta, cli()) == {"window": "Grand Theft Auto V", "region": (0, 240, 701, 141),
                                                "resize": (320, 64), "fps": 8.0}
    # --region alone is a screen region (not inside the recorded window); --resize and --fps override
    assert gta_capture_options(meta, cli(region=(10, 20, 640, 128), resize=(160, 32), fps=5.0)) == {
        "window": None, "region": (10, 20, 640, 128), "resize": (160, 32), "fps": 5.0}
    assert gta_capture_options(meta, cli(window="GTA5")) == {"window": "GTA5", "region": None,
                                                              "resize": (320, 64), "fps": 8.0}


def test_an_older_checkpoint_without_capture_still_gets_its_frame_size():
    assert gta_capture_options({"frame_shape": [180, 320, 3]}, cli()) == {
        "window": "Grand Theft Auto V", "region": None, "resize": (320, 180), "fps": 10.0}
    with pytest.raises(CaptureError, match=r"resize \(--resize\).*positive"):
        check_resize((0, 10))


def test_a_region_that_does_not_fit_the_window_is_refused():
    window = (8, 31, 800, 600)
    assert place_region((0, 240, 701, 141), window, "GTA") == (8, 271, 701, 141)
    assert place_region(None, window, "GTA") == window
    assert place_region((5, 6, 7, 8), None) == (5, 6, 7, 8)
    with pytest.raises(CaptureError, match=r"region 701x141 at \(0, 500\) \(--region, relative to the window\) does "
                                           r"not fit window 'GTA': its client area is 800x600, smaller than the "
                                           r"region needs \(701x641\)"):
        place_region((0, 500, 701, 141), window, "GTA")


def test_a_grab_of_another_size_is_noted():
    meta = {"capture": RECORDED}
    game = GTABackend(GTAConfig(resize=(320, 64), wait_for_start=False), capture=SyntheticCapture(141, 701))
    assert capture_size_note(meta, game) is None
    small = GTABackend(GTAConfig(resize=(320, 64), wait_for_start=False), capture=SyntheticCapture(120, 640))
    note = capture_size_note(meta, small)
    assert note.startswith("note: the game grab is 640x120, smaller than the 701x141") and "320x64" in note


@pytest.fixture(scope="module")
def gta_run(tmp_path_factory):
    """A GTA recording at --resize 80x45 from a 160x90 screen, and PilotNet trained on it for one epoch."""
    from e2e_course.learn.train import train
    root = tmp_path_factory.mktemp("gta")
    for ep in range(3):
        frames = [pad_frame(0.3 * ((i % 7) - 3) / 3, rt=0.5) for i in range(30)] + [pad_frame(buttons={6})]
        js = ScriptedJoystick(frames)
        game = GTABackend(GTAConfig(resize=(80, 45), fps=10, wait_for_start=False), capture=SyntheticCapture(90, 160),
                          hooks=GTAHooks(sleep=lambda s: None))
        record_human(game, root / "data", driver=GamepadDriver(GamepadReader(PadMapping(), joystick=js,
                                                                             pump=js.advance), say=None))
    result = train(root / "data", "pilotnet", root / "run", preset="quick", epochs=1, progress=False, log=None)
    return root, result.best_checkpoint


def test_training_carries_the_capture_into_the_checkpoint(gta_run):
    root, ckpt = gta_run
    manifest_capture = open_dataset(root / "data").manifest["settings"]["capture"]
    assert manifest_capture["resize"] == [80, 45] and manifest_capture["size"] == [160, 90]
    driver = ModelDriver(ckpt)
    assert driver.meta["capture"] == manifest_capture and driver.meta["frame_shape"] == [45, 80, 3]


def test_drive_picks_up_the_recorded_size_and_drives(gta_run):
    _, ckpt = gta_run
    driver = ModelDriver(ckpt)
    pad = MemoryVirtualPad()
    game = gta_backend(cli(), driver.meta, settings={"wait_for_start": False, "supervisor_key": None},
                       capture=SyntheticCapture(90, 160), vpad=SafePad(pad, watchdog=False), human=idle_pad(),
                       hooks=GTAHooks(sleep=lambda s: None))
    assert game.frame_shape == (45, 80, 3) and game.fps == 10.0
    with game:
        summary = run_episode(game, driver, max_steps=5)
    assert summary.steps == 5 and len(pad.sent) >= 5
    # a size other than the learned one is refused before the car moves
    other = gta_backend(cli(resize=(100, 50)), driver.meta,
                        settings={"wait_for_start": False, "supervisor_key": None, "hold_on_close": 0.0},
                        capture=SyntheticCapture(90, 160), vpad="memory", human=idle_pad(),
                        hooks=GTAHooks(sleep=lambda s: None))
    with other, pytest.raises(ModelMismatchError, match=r"trained on frames \(45, 80, 3\).*\(50, 100, 3\)"):
        run_episode(other, driver, max_steps=5)
