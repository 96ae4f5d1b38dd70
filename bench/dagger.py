"""A DAgger round's rollouts driven side by side against one at a time, in one run (notebook 04;
``e2e-course pipeline --iterations K``).

    nice python bench/dagger.py [--run runs/laptop] [--rollouts 4] [--seconds 10] [--rounds 2] [--batch K]

For PilotNet and EfficientNet-Lite0, :func:`~e2e_course.experiments.dagger.record_dagger` records
``--rollouts`` episodes of ``--seconds`` on ``cruise`` (beta 0.5, every frame labelled by the expert and
written to a dataset) twice: one episode at a time (batch 1) and side by side, one batched forward per
step (K from :func:`~e2e_course.drive.lockstep.auto_batch` unless ``--batch`` is given). Rounds are
interleaved; the table shows recorded frames per second (medians) and their ratio. ``--run`` takes
``<run>/<kind>/best.pt``; otherwise a tiny checkpoint is trained on the sample dataset (speed does
not depend on how well it drives).
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import torch

from e2e_course.data.dataset import open_dataset
from e2e_course.experiments.dagger import DaggerPlan, record_dagger
from e2e_course.report.figures import display_name

from suite import KINDS, checkpoint

def frames_per_s(plan: DaggerPlan, out: Path) -> float:
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    record_dagger(out, plan)
    return len(open_dataset(out)) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", type=Path, default=None)
    ap.add_argument("--rollouts", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--batch", type=int, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        for kind in KINDS:
            plan = DaggerPlan(str(checkpoint(kind, args.run, scratch)), {"cruise": args.rollouts}, args.seconds, 0.5,
                              5000, 20, batch=args.batch)
            one, side = [], []
            for _ in range(args.rounds):
                one.append(frames_per_s(DaggerPlan(**{**plan.__dict__, "batch": 1}), scratch / "one"))
                side.append(frames_per_s(plan, scratch / "side"))
            rows.append((display_name(kind), statistics.median(one), statistics.median(side),
                         open_dataset(scratch / "side").manifest["settings"]["side_by_side"]["cruise"]))
    print(f"DAgger rollouts: {args.rollouts} episodes of {args.seconds:g} s on cruise, beta 0.5, 1 CPU thread, "
          f"median of {args.rounds} interleaved rounds (recorded frames/s)")
    print(f"| model | one at a time | side by side | K (batch {args.batch or 'auto'}) | ratio |")
    print("|---|---|---|---|---|")
    for name, one, side, k in rows:
        print(f"| {name} | {one:.1f} | {side:.1f} | {k} | {side / one:.2f}x |")


if __name__ == "__main__":
    main()
