"""Do NVIDIA's side cameras help? PilotNet trained on the same expert driving seen by the centre
camera only and by the centre and side cameras, driven on the same benchmark seeds, compared paired.

    nice python bench/side_cameras.py [--preset laptop] [--offset M] [--levels cruise,traffic,curves]

Both record the preset's expert steps (``collect_steps``: 12,000 on laptop, the same seeds and
episodes). ``with``: each step also seen from cameras ``--offset`` m left and right (a third of
the frames are centre frames, two thirds side frames labelled to steer back in 2 s); with the
preset's own offset this is the run folder's ``data``, as the pipeline records it. ``without``:
the centre camera only. Both train with the preset's settings (the same number of training
frames, drawn from each side's data) and drive the same levels' held-out seeds; the table gives
autonomy and time to failure with 95 % intervals and the paired verdict. Runs are kept under
``runs/<preset>/side-cameras``.
"""
from __future__ import annotations

import argparse


def main() -> None:
    from e2e_course.benchmark import model_spec, run_suite
    from e2e_course.collect import collect
    from e2e_course.notebook import ensure_data, run_folder
    from e2e_course.pipeline import train_one
    from e2e_course.presets import get_preset
    from e2e_course.report import comparison_lines, suite_table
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
    if offset == p.side_cameras_m:          # the pipeline's own data and model
        with_data, with_run = ensure_data(p), run / "pilotnet"
    else:
        with_data, with_run = root / "with-data", root / "with"
        collect(with_data, frames=p.collect_steps * 3, seed=0, preset=p, side_cameras=offset, progress=False)
    collect(root / "centre-data", frames=p.collect_steps, seed=0, preset=p, side_cameras=0, progress=False)
    models = {"without": train_one(root / "centre-data", "pilotnet", root / "without", p, 0, None, False, False, quiet),
              "with": train_one(with_data, "pilotnet", with_run, p, 0, None, False, False, quiet)}
    suite = run_suite({k: model_spec(m["checkpoint"]) for k, m in models.items()}, a.levels, p, root,
                      workers=a.workers, progress=False, log=quiet)
    labels = {"without": "PilotNet, centre camera", "with": f"PilotNet, side cameras at {offset:g} m"}
    print(f"{p.name} preset, {p.collect_steps} expert steps each, best validation loss: without "
          f"{models['without']['best_val_loss']:.4f}, with {models['with']['best_val_loss']:.4f} "
          "(validation frames differ: each model's own data)")
    print(suite_table(suite, labels))
    print("\n".join(comparison_lines(suite, "without", "with", labels)))


if __name__ == "__main__":
    main()
