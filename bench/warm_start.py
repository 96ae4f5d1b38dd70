"""One Fig. 9 round trained two ways on the same data: warm-started from the previous round's
weights for half the epochs (what ``e2e-course pipeline --iterations K`` does) against fresh
weights for every epoch (``--rounds-from-scratch``), then both driven on the round's levels and
seeds (notebook 04, section 6).

    nice python bench/warm_start.py --run runs/laptop [--way mix] [--round 1] [--models pilotnet,efficientnet_lite0]

Reads the finished round from ``<run>/iterations`` (made by ``e2e-course pipeline --preset laptop
--iterations 3 --out runs/laptop``): its warm checkpoint, training time and evaluation. Trains the
from-scratch model into ``<run>/bench/warm-start/`` (resumable; a rerun reuses it) and evaluates it
on the same seeds. Prints, per model, training time (a transfer model's feature pass apart) and
epochs, best validation loss (round 0's validation frames), and per level the autonomy of each with
the paired difference.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from e2e_course.evaluation.benchmark import model_spec, run_suite
from e2e_course.evaluation.stats import compare_runs
from e2e_course.experiments.iterations import IterationConfig, iterations_folder, round0_data, round_data
from e2e_course.learn.train import TrainConfig
from e2e_course.learn.train_one import read_done, train_one
from e2e_course.presets import Fig9Scope, cpu_name, default_workers, get_preset
from e2e_course.report.figures import display_name
from e2e_course.sim.scenarios import level_names


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", type=Path, default=Path("runs/laptop"))
    ap.add_argument("--way", choices=("mix", "dagger"), default="mix")
    ap.add_argument("--round", type=int, default=1)
    ap.add_argument("--models", default=",".join(Fig9Scope().models))
    args = ap.parse_args()
    preset = get_preset(json.loads((args.run / "preset.json").read_text())["preset"])
    models, levels = args.models.split(","), Fig9Scope().levels
    root = iterations_folder(args.run, levels, Fig9Scope().models)
    if not (root / args.way / f"round-{args.round}").is_dir():
        raise SystemExit(f"--run: {root / args.way / f'round-{args.round}'} is missing; make it with "
                         f"e2e-course pipeline --preset {preset.name} --iterations {args.round} --out {args.run}")
    base = round0_data(args.run, root, preset)
    evaluation = IterationConfig(preset=preset, levels=levels, workers=default_workers(), progress=False).evaluation()
    out = args.run / "bench" / "warm-start" / f"{args.way}-round-{args.round}"
    rows, verdicts = [], []
    for kind in models:
        warm_dir = root / args.way / f"round-{args.round}" / kind
        data = round_data(root, base, args.way, args.round, kind)
        config = TrainConfig.from_preset(preset, model=kind, seed=0, split_folders=1)
        scratch = train_one(data, out / kind, config, progress=True, log=print)
        run_suite({kind: model_spec(scratch["checkpoint"])}, evaluation, out, log=print)
        warm = read_done(warm_dir)
        for how, done in (("warm start", warm), ("from scratch", scratch)):
            rows.append((display_name(kind), how, done["seconds"] - done["feature_seconds"], done["feature_seconds"],
                         len(done["history"]), done["best_val_loss"]))
        for level in level_names(levels):
            a, b = (json.loads((folder / "eval" / level / f"{kind}.json").read_text())
                    for folder in (warm_dir.parent, out))
            c = compare_runs(a, b, name_a="warm start", name_b="from scratch")
            verdicts.append((display_name(kind), level, a["autonomy_percent"], b["autonomy_percent"],
                             c.differences["autonomy_percent"].verdict))
    print(f"\n{args.way} round {args.round} of {root} ({preset.name} preset), CPU: {cpu_name()}\n")
    print("| model | training | training s | feature pass s | epochs run | best val loss |\n"
          "|---|---|---:|---:|---:|---:|")
    for name, how, wall, features, epochs, loss in rows:
        print(f"| {name} | {how} | {wall:.0f} | {features:.0f} | {epochs} | {loss:.4f} |")
    for name in dict.fromkeys(r[0] for r in rows):
        w, s = (r[2] for r in rows if r[0] == name)
        print(f"{name}: warm start trains in {w / s:.2f}x the from-scratch time (feature pass apart: it depends on "
              "what the cache already holds, not on the start)")
    print(f"\n| model | level | warm autonomy % | from scratch % | paired, {evaluation.episodes} episodes of "
          f"{evaluation.seconds:g} s |\n|---|---|---:|---:|---|")
    for name, level, a, b, verdict in verdicts:
        print(f"| {name} | {level} | {a:.1f} | {b:.1f} | {verdict} |")


if __name__ == "__main__":
    main()
