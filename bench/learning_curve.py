"""Validation loss against training-set size, from scratch (PilotNet) against transfer
(EfficientNet-Lite0, and VGG-19 with --vgg19 when its weights are present), on one dataset.

    nice python bench/learning_curve.py [--preset laptop] [--data runs/laptop/data] [--sizes 500,2000,10000]

Each point is a full training run (the preset's epochs, early stopping) on that many training
frames, scored on the same validation frames; runs are kept under runs/<preset>/learning-curve
and resumed. The table prints the best validation loss per size and model, and the ratio of
transfer to scratch.
"""
from __future__ import annotations

import argparse


def main() -> None:
    from e2e_course.learn.learning_curve import learning_curve
    from e2e_course.notebook import ensure_data, run_folder
    from e2e_course.presets import get_preset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="laptop")
    ap.add_argument("--data", default=None, help="dataset folder (default: the preset's run folder, recorded if missing)")
    ap.add_argument("--sizes", default="500,2000,10000")
    ap.add_argument("--vgg19", action="store_true", help="add VGG-19 (needs its ImageNet weights)")
    a = ap.parse_args()
    p = get_preset(a.preset)
    data = a.data or ensure_data(p)
    kinds = ["pilotnet", "efficientnet_lite0"] + (["vgg19"] if a.vgg19 else [])
    curve = learning_curve(data, run_folder(p) / "learning-curve", kinds, [int(s) for s in a.sizes.split(",")], p)
    print(f"best validation MSE by training frames ({p.name} preset, same validation frames)")
    print(f"{'frames':>8} " + " ".join(f"{k:>20}" for k in kinds) + f" {'transfer / scratch':>20}")
    for i, (n, _, _) in enumerate(curve["pilotnet"]):
        losses = [curve[k][i][1] for k in kinds]
        print(f"{n:8d} " + " ".join(f"{v:20.4f}" for v in losses) + f" {losses[1] / losses[0]:20.2f}")


if __name__ == "__main__":
    main()
