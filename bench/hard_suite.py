"""The hard suite's table and figure: the scripted expert, the constant driver and a run's models on
every ``hard`` level, at the run's preset (docs/site/benchmark.md, notebook 04).

    nice python bench/hard_suite.py --run runs/laptop [--figure docs/figures/laptop-hard-benchmark.png]

Results go to ``<run>/hard/eval/<level>/<driver>.json`` and resume: a level whose settings changed
is driven again, the others are kept. Prints the suite's table (autonomy and time to failure with
95 % intervals), each model against the expert paired on the same seeds, and which levels leave a
model measurably below 95 % autonomy (the interval's upper end below 95).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from e2e_course.evaluation.benchmark import CONSTANT, EXPERT, model_spec, run_suite
from e2e_course.evaluation.metrics import EvalConfig
from e2e_course.evaluation.stats import intervals_of
from e2e_course.experiments.pipeline import plan_models
from e2e_course.plotting import pyplot
from e2e_course.presets import cpu_name, default_workers
from e2e_course.report.figures import display_name, plot_suite
from e2e_course.report.run_report import comparison_lines, suite_table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", type=Path, default=Path("runs/laptop"))
    ap.add_argument("--figure", type=Path, default=None, help="also save the suite's figure here (PNG)")
    args = ap.parse_args()
    preset = json.loads((args.run / "preset.json").read_text())["preset"]
    kinds = [k for k in plan_models()[0] if (args.run / k / "best.pt").is_file()]
    drivers = {**{k: model_spec(args.run / k / "best.pt") for k in kinds}, "expert": EXPERT, "constant": CONSTANT}
    config = EvalConfig.from_preset(preset, levels="hard", workers=default_workers(), progress=True)
    t0 = time.perf_counter()
    suite = run_suite(drivers, config, args.run / "hard", log=print)
    labels = {k: display_name(k) for k in kinds}
    print(f"\nhard suite, {preset} preset: {config.episodes} episodes of {config.seconds:g} s per level, "
          f"{time.perf_counter() - t0:.0f} s on {config.workers} workers ({cpu_name()})\n")
    print(suite_table(suite, labels))
    for kind in kinds:
        print("\n".join(comparison_lines(suite, "expert", kind)))
        below = [level for level, res in suite["levels"].items()
                 if intervals_of(res["drivers"][kind])["autonomy_percent"].high < 95.0]
        print(f"{labels[kind]}: measurably below 95 % autonomy on {len(below)} level(s): {', '.join(below) or '-'}")
    if args.figure:
        fig = plot_suite(suite, labels)
        (fig if fig is not None else pyplot().gcf()).savefig(args.figure, dpi=90, metadata={"Software": None})
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
