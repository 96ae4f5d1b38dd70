"""Every way out of model driving leaves the virtual pad at neutral steering with the brake applied."""
import subprocess
import sys
import textwrap
import time

import pytest

from e2e_course.drive.backends.gta import GTABackend, GTAConfig, GTAHooks
from e2e_course.controls import NEUTRAL, Controls
from e2e_course.drive.drivers.base import Driver, DriverOutput
from e2e_course.gta.deps import CaptureError
from e2e_course.gta.fakes import SyntheticCapture
from e2e_course.gta.vpad import SAFE, MemoryVirtualPad, SafePad
from e2e_course.drive.loop import run_episode

MODEL = Controls(30, 40)


class FlakyModel(Driver):
    """Drives MODEL, then raises ``exc`` (or stalls ``stall`` seconds) at step ``at``."""

    def __init__(self, at, exc=None, stall=0.0):
        self.at, self.exc, self.stall, self.n = at, exc, stall, 0

    def act(self, obs):
        self.n += 1
        if self.n == self.at:
            if self.exc is not None:
                raise self.exc
            time.sleep(self.stall)
        return DriverOutput(MODEL, strategy="model")


def backend(pad, capture=None, **kw):
    kw.setdefault("watchdog", False)
    safe = SafePad(pad, watchdog=kw.pop("watchdog"), stall_seconds=kw.pop("stall_seconds", 0.5))
    return GTABackend(GTAConfig(fps=50, wait_for_start=False, supervisor_key=None),
                      capture=capture or SyntheticCapture(), vpad=safe, hooks=GTAHooks(sleep=lambda s: None))


@pytest.mark.parametrize("exc", [RuntimeError("model crashed"), KeyboardInterrupt()])
def test_exception_or_ctrl_c_brakes(exc):
    pad = MemoryVirtualPad()
    with pytest.raises(type(exc)):
        with backend(pad) as b:
            run_episode(b, FlakyModel(at=4, exc=exc), max_steps=20)
    sent = [c for _, c in pad.sent]
    assert sent[:4] == [NEUTRAL, MODEL, MODEL, MODEL]        # parked at reset, then three model steps
    assert sent[-1] == SAFE and SAFE == Controls(0, -60)
    assert type(exc).__name__ in b.pad.stops and pad.closed


def test_capture_failure_brakes_and_raises_clear_error():
    pad = MemoryVirtualPad()
    b = backend(pad, capture=SyntheticCapture(fail_at=3))
    with pytest.raises(CaptureError, match="screen capture failed: window closed"):
        run_episode(b, FlakyModel(at=-1), max_steps=20)
    assert pad.last == SAFE and b.pad.stops == ["capture failure"]
    b.close()


def test_quit_and_close_brake():
    pad = MemoryVirtualPad()
    b = backend(pad)
    run_episode(b, FlakyModel(at=-1), max_steps=3)
    assert pad.last == MODEL
    b.close()
    assert pad.last == SAFE and pad.closed and b.pad.stops == ["close"]
    b.close()                                    # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        b.pad.send(MODEL)


def test_watchdog_logic_with_a_fake_clock():
    now = [0.0]
    pad = MemoryVirtualPad()
    safe = SafePad(pad, stall_seconds=0.5, brake_seconds=3.0, watchdog=False, clock=lambda: now[0])
    assert safe.check(10.0) is None              # never armed: nothing to stop
    safe.send(MODEL)
    assert safe.check(0.5) is None and pad.last == MODEL
    assert safe.check(0.51) == "stall" and pad.last == SAFE
    assert safe.check(0.7) is None               # one stop per stall, brake held
    assert safe.check(3.5) is None
    assert safe.check(3.52) == "release" and pad.last == NEUTRAL   # GTA reverses if the brake stays on
    now[0] = 4.0
    safe.send(MODEL)                             # the loop recovered: re-armed
    assert safe.check(4.4) is None and safe.check(4.6) == "stall"
    assert safe.stops == ["stall", "stall"]
    safe.close()


def test_watchdog_thread_brakes_a_stalled_loop():
    pad = MemoryVirtualPad()
    b = backend(pad, watchdog=True, stall_seconds=0.2)
    run_episode(b, FlakyModel(at=3, stall=1.0), max_steps=5)
    b.close()
    sent = [c for _, c in pad.sent]
    first_safe = sent.index(SAFE)
    assert sent[:first_safe] == [NEUTRAL, MODEL, MODEL]     # braked during the stall of step 3 ...
    assert MODEL in sent[first_safe:]                       # ... and the model drove again after it
    assert b.pad.stops[0] == "stall"


def test_failing_device_still_attempts_safe_stop():
    pad = MemoryVirtualPad(fail_after=2)
    safe = SafePad(pad, watchdog=False)
    safe.send(MODEL)
    safe.send(MODEL)
    with pytest.raises(OSError, match="simulated device failure"):
        safe.send(MODEL)
    assert safe.stops and safe.stops[0].startswith("send failed: OSError")
    assert "device failed" in safe.stops[0]
    safe.close()


def test_interpreter_exit_brakes(tmp_path):
    log = tmp_path / "sent.txt"
    code = textwrap.dedent(f"""
        from e2e_course.controls import Controls
        from e2e_course.gta.vpad import SafePad, VirtualPad
        class FilePad(VirtualPad):
            def send(self, c):
                with open({str(log)!r}, "a") as f:
                    f.write(f"{{c.steering}} {{c.throttle}}\\n")
        pad = SafePad(FilePad(), watchdog=False)
        pad.send(Controls(50, 60))
        # the script ends without close(): atexit must brake
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert log.read_text().splitlines() == ["50.0 60.0", "0.0 -60.0"]
