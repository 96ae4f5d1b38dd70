"""Do NVIDIA's side cameras help? PilotNet trained on the same expert driving seen by the centre
camera only and by the centre and side cameras, driven on the same benchmark seeds, compared paired.

    nice python bench/side_cameras.py [--preset laptop] [--offset 1.0] [--levels cruise,traffic,curves]

Both record the preset's expert steps (``collect_steps``: 18,000 on laptop, the same seeds and
episodes). ``without``: the centre camera only; for a preset without side cameras (all of them)
that is the run folder's ``data`` and ``pilotnet``, as the pipeline made them. ``with``: each
step also seen from cameras ``--offset`` m left and right (a third of the frames are centre
frames, two thirds side frames labelled to steer back in 2 s). Both train with the preset's
settings (the same number of training frames, drawn from each side's data) and drive the same
levels' held-out seeds; the table gives autonomy and time to failure with 95 % intervals, the
paired verdict per level and pooled over the levels. Runs are kept under
``runs/<preset>/side-cameras``.
"""
from __future__ import annotations

import argparse


def main() -> None:
    from e2e_course.evaluation.benchmark import model_spec, run_suite
    from e2e_course.evaluation.metrics import EvalConfig
    from e2e_course.record.collect import collect
    from e2e_course.notebook import run_folder
    from e2e_course.learn.train import TrainConfig
    from e2e_course.learn.train_one import train_one
    from e2e_course.presets import get_preset
    from e2e_course.report.run_report import comparison_lines, suite_table
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="laptop")
    ap.add_argument("--offset", type=float, default=None, help="metres (default: the preset's, else 1)")
    ap.add_argument("--levels", default="cruise,traffic,curves")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    p = get_preset(a.preset)
    run, quiet = run_folder(p), (lambda m: None)
    root = run / "side-cameras"
    offset = a.offset or p.side_cameras_m or 1.0
    data = {"without": root / "centre-data", "with": root / "with-data"}
    runs = {"without": root / "without", "with": root / "with"}
    own = "with" if p.side_cameras_m == offset else "without" if not p.side_cameras_m else None
    if own:                                  # the pipeline's own data and model are one side
        data[own], runs[own] = run / "data", run / "pilotnet"
    for side, cameras in (("without", 0), ("with", offset)):
        collect(data[side], frames=p.collect_steps * (3 if cameras else 1), seed=0, preset=p,
                side_cameras=cameras, progress=False)
    models = {k: train_one(data[k], runs[k], TrainConfig.from_preset(p, model="pilotnet"), progress=False, log=quiet) for k in data}
    config = EvalConfig.from_preset(p, levels=a.levels, workers=a.workers, progress=False)
    suite = run_suite({k: model_spec(m["checkpoint"]) for k, m in models.items()}, config, root, log=quiet)
    labels = {"without": "PilotNet, centre camera", "with": f"PilotNet, side cameras at {offset:g} m"}
    print(f"{p.name} preset, {p.collect_steps} expert steps each, best validation loss: without "
          f"{models['without']['best_val_loss']:.4f}, with {models['with']['best_val_loss']:.4f} "
          "(validation frames differ: each model's own data)")
    print(suite_table(suite, labels))
    print("\n".join(comparison_lines(suite, "without", "with", labels)))
    print(pooled_line(suite, labels))


def pooled_line(suite: dict, labels: dict) -> str:
    """Autonomy per episode, paired over every (level, seed) of the suite."""
    from e2e_course.evaluation.stats import paired_difference
    a, b = ([e["autonomy_percent"] for res in suite["levels"].values() for e in res["drivers"][k]["per_episode"]]
            for k in ("without", "with"))
    d = paired_difference(a, b, name_a=labels["without"], name_b=labels["with"], unit="%")
    return f"- pooled over {len(suite['levels'])} levels ({len(a)} episodes): autonomy per episode: {d.verdict} (difference {d.difference})"


if __name__ == "__main__":
    main()
