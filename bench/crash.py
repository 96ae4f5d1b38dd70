"""What a crash costs a recording: frames shown as recorded, frames kept, and whether it resumes.

    python bench/crash.py [--frames-before 60] [--after 0.7]

For one process and for two workers, ``e2e-course collect --preset quick`` is started with its
progress bar, and once the dataset holds ``--frames-before`` frames and ``--after`` more seconds
have passed, it is hit by: Ctrl-C (SIGINT to its process group, as a terminal sends it), SIGTERM to
the main process, kill -9 of the main process, kill -9 of one worker (workers only), and, where
this runs as root, a full disk (a 3 MB tmpfs). "shown" is the last count its progress bar printed
before the crash, "kept" the frames the dataset holds once every process has ended, "lost" shown
minus kept; then ``collect`` runs again for 30 more frames and the table says what it did.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from e2e_course.data.dataset import open_dataset

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
COUNT = re.compile(rb"(\d+)/(\d+) \[")


class Run:
    """One ``collect`` in its own session, its progress bar's last count followed from stderr."""

    def __init__(self, out: Path, workers: int, frames: int = 3000):
        self.out, self.shown, self.text = out, 0, b""
        self.proc = subprocess.Popen([sys.executable, "-m", "e2e_course", "collect", "--out", str(out),
                                      "--preset", "quick", "--frames", str(frames), "--workers", str(workers)],
                                     env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        self.reader = threading.Thread(target=self._follow, daemon=True)
        self.reader.start()

    def _follow(self) -> None:
        for chunk in iter(lambda: self.proc.stderr.read1(4096), b""):
            self.text += chunk
            counts = COUNT.findall(chunk)
            if counts:
                self.shown = int(counts[-1][0])

    def committed(self) -> int:
        try:
            return open_dataset(self.out).manifest["counts"]["frames"]
        except Exception:  # noqa: BLE001  (not written yet, or mid-write)
            return 0

    def workers(self) -> list[int]:
        kids = Path(f"/proc/{self.proc.pid}/task/{self.proc.pid}/children").read_text().split()
        return [int(k) for k in kids if b"resource_tracker" not in Path(f"/proc/{k}/cmdline").read_bytes()]

    def end(self) -> str:
        self.proc.wait(timeout=120)
        self.reader.join(timeout=10)
        last = [line for line in re.split(rb"[\r\n]", self.text) if line.strip() and not COUNT.search(line)]
        said = last[-1].decode().replace(str(self.out), "DIR").split(": ", 1)[-1] if last else ""
        return f"exit {self.proc.returncode}" + (f": {said[:110]}" if said else "")


def wait_gone(pids, seconds: float = 60) -> None:
    end = time.time() + seconds
    while time.time() < end and any(Path(f"/proc/{p}").exists() and "Z" not in
                                    Path(f"/proc/{p}/stat").read_text().split()[2] for p in pids):
        time.sleep(0.1)


def crash(kind: str, workers: int, args, folder: Path) -> tuple:
    out = folder / f"{kind}-{workers}".replace(" ", "-")
    run = Run(out, workers, frames=200 if kind == "disk full" else 3000)
    if kind != "disk full":
        while run.committed() < args.frames_before and run.proc.poll() is None:
            time.sleep(0.05)
        time.sleep(args.after)
        kids, shown = run.workers(), run.shown
        if kind == "Ctrl-C":
            os.killpg(run.proc.pid, signal.SIGINT)
        elif kind == "SIGTERM":
            run.proc.send_signal(signal.SIGTERM)
        elif kind == "kill -9":
            run.proc.kill()
        else:
            os.kill(kids[0], signal.SIGKILL)
        ended = run.end()
        wait_gone(kids)
    else:
        ended = run.end()
        shown = run.shown
    kept = len(open_dataset(out))
    again = subprocess.run([sys.executable, "-m", "e2e_course", "collect", "--out", str(out), "--preset", "quick",
                            "--frames", str(kept + 30), "--workers", str(workers), "--no-progress"], env=ENV,
                           capture_output=True, text=True, check=False)
    resumed = f"+{len(open_dataset(out)) - kept} frames" if again.returncode == 0 else "refused"
    if kind == "disk full":
        resumed = "refused while full: " + again.stderr.strip().replace(str(out), "DIR").split(": ", 2)[-1][:60]
        shutil.rmtree(out)               # room for the next row
    return kind, "1 process" if workers == 1 else f"{workers} workers", shown, kept, max(shown - kept, 0), ended, resumed


def small_disk(folder: Path) -> Path | None:
    if os.geteuid() != 0:
        return None
    disk = folder / "disk"
    disk.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(disk)], capture_output=True,
                          check=False)
    return disk if done.returncode == 0 else None


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames-before", type=int, default=60, help="frames in the dataset before the crash")
    ap.add_argument("--after", type=float, default=0.7, help="seconds after that, so the crash hits mid-buffer")
    args = ap.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="e2e-bench-crash-"))
    rows = []
    try:
        for workers in (1, 2):
            kinds = ["Ctrl-C", "SIGTERM", "kill -9"] + (["kill -9 of a worker"] if workers > 1 else [])
            for kind in kinds:
                rows.append(crash(kind, workers, args, folder))
                print("  " + " | ".join(map(str, rows[-1])), flush=True)
        disk = small_disk(folder)
        if disk is not None:
            for workers in (1, 2):
                rows.append(crash("disk full", workers, args, disk))
            subprocess.run(["umount", "-l", str(disk)], check=False)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    print()
    print("| crash | recording | frames shown | frames kept | lost | how it ended | collect again |")
    print("|---|---|---:|---:|---:|---|---|")
    for kind, mode, shown, kept, lost, ended, resumed in rows:
        print(f"| {kind} | {mode} | {shown} | {kept} | {lost} | {ended} | {resumed} |")
    if disk is None:
        print("(disk full not measured: needs root to mount a small tmpfs)")


if __name__ == "__main__":
    main()
