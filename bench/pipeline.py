"""The main job's wall time, split by stage (the README's timing line and issue figures quote it).

    python bench/pipeline.py [--preset quick] [--out FOLDER] [--workers N]

Runs ``e2e-course pipeline`` from scratch in a fresh folder (a temporary one unless ``--out``) with
an empty feature cache beside it, as on a fresh install; stamps each line it prints as it arrives,
and prints the time between stage markers as a table (seconds and share of the whole), then the
benchmark's verdicts: each model against the constant driver, paired on the same seeds, per level,
with the 95 % interval of the difference in autonomy.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from e2e_course.presets import cpu_name

STAGES = (("[1/5]", "record the expert"), ("[2/5] train pilotnet", "train PilotNet"),
          ("[2/5] train efficientnet_lite0", "EfficientNet-Lite0: feature pass + head"),
          ("[2/5] train vgg19", "VGG-19: feature pass + head"), ("[3/5]", "benchmark (closed loop)"),
          ("[4/5]", "diagnose + report"))


def run(cmd: list[str], env: dict) -> tuple[list[tuple[float, str]], float]:
    """(seconds since start, line) for every printed line, and the total wall time."""
    t0, stamped = time.perf_counter(), []
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env) as p:
        for line in p.stdout:
            stamped.append((time.perf_counter() - t0, line.rstrip()))
    if p.returncode:
        sys.exit("\n".join(line for _, line in stamped[-20:]) + f"\npipeline failed with exit code {p.returncode}")
    return stamped, time.perf_counter() - t0


def split(stamped, total: float) -> list[tuple[str, float]]:
    starts = []
    for marker, name in STAGES:
        at = next((t for t, line in stamped if line.startswith(marker)), None)
        if at is not None:
            starts.append((name, at))
    ends = [t for _, t in starts[1:]] + [total]
    return [(name, end - start) for (name, start), end in zip(starts, ends)]


def verdicts(out: Path) -> list[str]:
    from e2e_course.evaluation.stats import compare_runs
    suite = json.loads((out / "metrics.json").read_text())["suite"]
    rows = []
    for level in suite["levels"]:
        folder = out / "eval" / level
        constant = json.loads((folder / "constant.json").read_text())
        for kind in ("pilotnet", "efficientnet_lite0", "vgg19"):
            if not (folder / f"{kind}.json").is_file():
                continue
            model = json.loads((folder / f"{kind}.json").read_text())
            c = compare_runs(constant, model, "autonomy_percent", name_a="constant", name_b=kind)
            d = c.differences["autonomy_percent"]
            rows.append(f"| {level} | {kind} | {c.autonomy[kind]} | {c.autonomy['constant']} | {d.difference} | "
                        f"{d.verdict} |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--out", help="run folder (must not exist yet; default: a temporary one)")
    ap.add_argument("--workers", type=int)
    a = ap.parse_args()
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="e2e-bench-")) / "run"
    if out.exists():
        sys.exit(f"--out {out}: exists; the bench times a run from scratch")
    cmd = [sys.executable, "-m", "e2e_course", "pipeline", "--preset", a.preset, "--out", str(out), "--no-progress"]
    cmd += ["--workers", str(a.workers)] if a.workers else []
    # a feature cache of its own: a first run on a fresh install finds none
    stamped, total = run(cmd, {**os.environ, "E2E_COURSE_CACHE": str(out.parent / f"{out.name}-feature-cache")})
    print(f"e2e-course pipeline --preset {a.preset}, from scratch | {cpu_name()}, "
          f"{len(os.sched_getaffinity(0))} cores")
    print("| stage | wall s | share |\n|---|---:|---:|")
    for name, seconds in split(stamped, total):
        print(f"| {name} | {seconds:.0f} | {seconds / total:.0%} |")
    print(f"| **all** | **{total:.0f}** ({total / 60:.1f} min) | 100% |")
    print("\n| level | model | autonomy % [95 %] | constant % [95 %] | paired difference per episode | verdict |")
    print("|---|---|---:|---:|---|---|")
    print("\n".join(verdicts(out)))


if __name__ == "__main__":
    main()
