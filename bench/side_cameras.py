"""Do NVIDIA's side cameras help? PilotNet trained on the expert's frames with and without side
cameras, the same number of frames each, driven on the same benchmark seeds, compared paired.

    nice python bench/side_cameras.py [--preset laptop] [--offset 1.0] [--levels cruise,traffic,curves]

``without``: the preset's frames from the centre camera (the run folder's ``data``, recorded if
missing, as the pipeline records it). ``with``: the same number of frames where each step also
records the cameras ``--offset`` m left and right (so a third of the frames are centre frames,
two thirds side frames labelled to steer back in 2 s). Both train with the preset's settings
and drive the same levels' held-out seeds; the table gives autonomy and time to failure with
95 % intervals and the paired verdict. Runs are kept under ``runs/<preset>/side-cameras``.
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
    ap.add_argument("--offset", type=float, default=1.0)
    ap.add_argument("--levels", default="cruise,traffic,curves")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    p = get_preset(a.preset)
    run, quiet = run_folder(p), (lambda m: None)
    root = run / "side-cameras"
    collect(root / "data", frames=p.collect_frames, seed=0, preset=p, side_cameras=a.offset, progress=False)
    models = {"without": train_one(ensure_data(p), "pilotnet", run / "pilotnet", p, 0, None, False, False, quiet),
              "with": train_one(root / "data", "pilotnet", root / "pilotnet", p, 0, None, False, False, quiet)}
    suite = run_suite({k: model_spec(m["checkpoint"]) for k, m in models.items()}, a.levels, p, root,
                      workers=a.workers, progress=False, log=quiet)
    labels = {"without": "PilotNet, centre camera", "with": f"PilotNet, side cameras at {a.offset:g} m"}
    print(f"{p.name} preset, {p.collect_frames} frames each, best validation loss: without "
          f"{models['without']['best_val_loss']:.4f}, with {models['with']['best_val_loss']:.4f} "
          "(validation frames differ: each model's own data)")
    print(suite_table(suite, labels))
    print("\n".join(comparison_lines(suite, "without", "with", labels)))


if __name__ == "__main__":
    main()
