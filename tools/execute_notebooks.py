"""Execute the course notebooks at a preset and store their outputs (what the committed pages show).

    python tools/execute_notebooks.py [--preset laptop] [NOTEBOOK ...]

Each notebook runs in a fresh kernel with ``E2E_COURSE_PRESET`` set, in ``notebooks/`` (so they
share ``runs/<preset>/`` with ``e2e-course pipeline --preset <preset>``). Then the outputs are
cleaned for the page: progress-bar widgets and their text, stderr, execution timestamps and the
widget state are dropped, and the notebook's header states the preset, the execution time and
the CPU it ran on. A notebook that fails is left as it was and the script exits non-zero.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from e2e_course.presets import cpu_name

ROOT = Path(__file__).resolve().parents[1]
WIDGET = "application/vnd.jupyter.widget-view+json"
PROGRESS = re.compile(r"\d+%\|[^|]*\| *\d+/\d+|it/s\]|IProgress not found")
HEADER = re.compile(r"\n*\*Outputs below: the `\w+` preset, executed in .*?\*\s*$", re.S)


def clean(nb) -> None:
    """Drop what a reader should not see: progress bars, stderr, timestamps, widget state."""
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
        if cell.cell_type != "code":
            continue
        kept = []
        for out in cell.outputs:
            if WIDGET in out.get("data", {}):
                continue
            if out.output_type == "stream" and (out.name == "stderr" or PROGRESS.search(out.text)):
                continue
            kept.append(out)
        cell.outputs = kept
    nb.metadata.pop("widgets", None)


def stamp_header(nb, preset: str, seconds: float) -> None:
    """State the preset and the execution time at the end of the notebook's first (title) cell."""
    first = nb.cells[0]
    minutes = f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"
    cores = len(os.sched_getaffinity(0))
    first.source = HEADER.sub("", first.source).rstrip() + (
        f"\n\n*Outputs below: the `{preset}` preset, executed in {minutes} on a {cores}-core {cpu_name()} "
        f"after `e2e-course pipeline --preset {preset}` (`python tools/execute_notebooks.py --preset {preset}`).*")


def execute(path: Path, preset: str, timeout: int) -> float:
    nb = nbformat.read(path, as_version=4)
    os.environ["E2E_COURSE_PRESET"] = preset
    t0 = time.perf_counter()
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    seconds = time.perf_counter() - t0
    clean(nb)
    stamp_header(nb, preset, seconds)
    nbformat.write(nb, path)
    return seconds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("notebooks", nargs="*", type=Path)
    ap.add_argument("--preset", default="laptop")
    ap.add_argument("--timeout", type=int, default=7200, help="seconds per cell")
    a = ap.parse_args()
    paths = a.notebooks or sorted((ROOT / "notebooks").glob("*.ipynb"))
    failed = []
    for path in paths:
        try:
            seconds = execute(path.resolve(), a.preset, a.timeout)
            print(f"{path.name}: {seconds / 60:.1f} min", flush=True)
        except Exception as exc:          # report every notebook, then fail
            failed.append(path.name)
            print(f"{path.name}: FAILED: {str(exc)[-2000:]}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
