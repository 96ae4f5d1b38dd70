"""Cost of a saliency map against a forward pass, side by side in one run (notebook 06 quotes it).

For PilotNet and for VGG-19 transfer (its frozen conv stack plus head) at batch 1 on the CPU
with one torch thread: the forward pass, VisualBackProp, Grad-CAM (forward + backward through
captum, with and without the pass that finds its layer) and occlusion (190 occluded copies of the 66x200 input at the default 12x20 window,
batched 64 per forward pass), each with its time over the forward pass. The methods are run
interleaved, round after round, and each cell is the median over the rounds; one untimed
warm-up call of each comes first, except VGG-19 occlusion (a minute per call).

    nice python bench/explain.py [--rounds 3] [--no-vgg-occlusion]

Both models have random weights (no ImageNet download here): the time does not depend on them.
"""
from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or "unknown CPU"


def forward(model, x):
    with torch.no_grad():
        model(x)


def cases(model, x, with_occlusion: bool) -> dict:
    from e2e_course.explain import gradcam_layer, saliency
    layer = gradcam_layer(model, x)
    timed = {"forward": lambda: forward(model, x),
             "VisualBackProp": lambda: saliency(model, x, "vbp"),
             "Grad-CAM": lambda: saliency(model, x, "gradcam"),
             "Grad-CAM, layer": lambda: saliency(model, x, "gradcam", layers=[layer])}
    if with_occlusion:
        timed["occlusion"] = lambda: saliency(model, x, "occlusion")
    return timed


def seconds(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(argv=None) -> None:
    from e2e_course.models import INPUT_SHAPE, PilotNet, VGG19Transfer
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--no-vgg-occlusion", action="store_true", help="leave out VGG-19 occlusion (~1 min a call)")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    x = torch.randn(1, *INPUT_SHAPE)
    models = {"PilotNet": PilotNet().eval(), "VGG-19": VGG19Transfer().eval()}
    table = {"PilotNet": cases(models["PilotNet"], x, True),
             "VGG-19": cases(models["VGG-19"], x, not a.no_vgg_occlusion)}
    for name, timed in table.items():            # warm-up: captum import, allocator, first-call costs
        for method, fn in timed.items():
            if not (name == "VGG-19" and method == "occlusion"):
                fn()
    times = {(name, method): [] for name, timed in table.items() for method in timed}
    for _ in range(a.rounds):
        for name, timed in table.items():
            for method, fn in timed.items():
                times[name, method].append(seconds(fn))

    print(f"CPU: {cpu_name()} | torch {torch.__version__}, {torch.get_num_threads()} thread | batch 1, "
          f"input {tuple(INPUT_SHAPE)} | medians of {a.rounds} interleaved rounds | random weights")
    methods = ["forward", "VisualBackProp", "Grad-CAM", "Grad-CAM, layer", "occlusion"]
    print(f"\n{'':16}" + "".join(f"{name:>22}" for name in table))
    for method in methods:
        cells = []
        for name in table:
            if (name, method) not in times:
                cells.append(f"{'(left out)':>22}")
                continue
            ms = 1e3 * float(np.median(times[name, method]))
            ratio = ms / (1e3 * float(np.median(times[name, "forward"])))
            cells.append(f"{ms:10.1f} ms" + ("" if method == "forward" else f"{ratio:8.1f}x").rjust(9))
        print(f"{method:16}" + "".join(cells))
    print("\n(x: time over the same model's forward pass. Grad-CAM finds its layer by running the model once;\n"
          "'Grad-CAM, layer' is given it, as a loop over frames would do.)")


if __name__ == "__main__":
    main()
