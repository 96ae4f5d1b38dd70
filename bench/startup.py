"""Start-up cost of the command line, side by side in one run (the README's Figures quote it).

    python bench/startup.py [--runs 5]

Each round runs, in fresh interpreters and interleaved: ``e2e-course --help``, ``import e2e_course``,
and, for reference, ``import torch`` and ``import highway_env`` (what printing help cost when the
command modules imported them at the top). The table gives median wall times and the ratio to
``e2e-course --help``; a last line says whether ``--help`` loaded torch or highway-env.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

CASES = {
    "e2e-course --help": [sys.executable, "-m", "e2e_course", "--help"],
    "import e2e_course": [sys.executable, "-c", "import e2e_course"],
    "import torch": [sys.executable, "-c", "import torch"],
    "import highway_env": [sys.executable, "-c", "import highway_env"],
}
PROBE = ("import sys, contextlib, io\nfrom e2e_course.cli import main\n"
         "with contextlib.redirect_stdout(io.StringIO()):\n    try:\n        main(['--help'])\n"
         "    except SystemExit:\n        pass\nprint(sorted(m for m in ('torch', 'highway_env') if m in sys.modules))")


def timed(cmd) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    times = {name: [] for name in CASES}
    for r in range(a.runs):
        for name in (list(CASES) if r % 2 == 0 else list(CASES)[::-1]):
            times[name].append(timed(CASES[name]))
    base = statistics.median(times["e2e-course --help"])
    print(f"median of {a.runs} fresh interpreters each, interleaved")
    print("| what | wall s | x --help |\n|---|---:|---:|")
    for name, ts in times.items():
        m = statistics.median(ts)
        print(f"| {name} | {m:.3f} | {m / base:.1f} |")
    loaded = subprocess.run([sys.executable, "-c", PROBE], check=True, capture_output=True, text=True).stdout.strip()
    print(f"modules --help loaded among torch and highway_env: {loaded}")


if __name__ == "__main__":
    main()
