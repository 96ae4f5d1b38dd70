"""Cost of a saliency map against a forward pass, side by side in one run (notebook 06 quotes it).

For PilotNet and for VGG-19 transfer (its frozen conv stack plus head) at batch 1 on the CPU
with one torch thread: the forward pass, VisualBackProp, Grad-CAM (forward + backward through
captum, with and without the pass that finds its layer) and occlusion (190 occluded copies of the 66x200 input at the default 12x20 window,
batched 64 per forward pass), each with its time over the forward pass. The methods are run
interleaved, round after round, and each cell is the median over the rounds; one untimed
warm-up call of each comes first, except VGG-19 occlusion (a minute per call).

Then the closed loop of ``e2e-course drive`` (PilotNet through the model driver, the dashcam at
15 Hz, the course scenario): without a video, with ``--video`` (the frames drawn with their
top-down inset) and with ``--video --saliency vbp`` (and ``gradcam``): loop FPS, median over
interleaved rounds on the same seed, and the ratio to plain driving in the same run.

    nice python bench/explain.py [--rounds 3] [--no-vgg-occlusion] [--checkpoint best.pt] [--loop-steps 150]

Both models have random weights (no ImageNet download here): the time does not depend on them;
the closed loop takes a trained PilotNet with ``--checkpoint`` (else an untrained one, saved as
training saves it).
"""
from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from e2e_course.presets import cpu_name  # noqa: E402


def forward(model, x):
    with torch.no_grad():
        model(x)


def cases(model, x, with_occlusion: bool) -> dict:
    from e2e_course.explain.methods import gradcam_layer, saliency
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


def untrained_pilotnet(folder: Path, frame_shape) -> Path:
    """A freshly initialised PilotNet saved like train() saves one."""
    from e2e_course.learn.checkpoint import make_meta, save_checkpoint
    from e2e_course.learn.models import PilotNet
    from e2e_course.data.preprocess import default_config
    torch.manual_seed(0)
    model = PilotNet()
    meta = make_meta(model, default_config(frame_shape, "dashcam").to_dict(), "untrained", 0, float("nan"),
                     frame_shape=list(frame_shape), backend="highway", view="dashcam")
    return save_checkpoint(folder / "pilotnet-untrained.pt", model, meta)


def drive_loops(checkpoint, steps: int, rounds: int, vehicles: int = 20) -> None:
    """``e2e-course drive`` with and without its video and saliency overlay: loop FPS side by side."""
    from e2e_course.drive.backends.highway import HighwayBackend
    from e2e_course.drive.drivers.model import ModelDriver
    from e2e_course.drive.loop import run_episode
    from e2e_course.sim.scenarios import EVAL_SEED_BASE
    from e2e_course.explain.maps import Explainer
    from e2e_course.drive.video import VideoObserver
    backend = HighwayBackend(scenario={"vehicles_count": vehicles, "duration": 10_000}, view="dashcam")
    tmp = Path(tempfile.mkdtemp(prefix="e2e-bench-explain-"))
    driver = ModelDriver(checkpoint or untrained_pilotnet(tmp, backend.frame_shape), device="cpu")

    def video(method=None):
        overlay = Explainer.from_driver(driver, method) if method else None
        return [VideoObserver(stride=1, scale=3, title="pilotnet drives", inset=backend.topdown, saliency=overlay)]
    runs = {"drive (no video)": list, "drive --video": video,
            "drive --video --saliency vbp": lambda: video("vbp"),
            "drive --video --saliency gradcam": lambda: video("gradcam")}
    fps = {name: [] for name in runs}
    for r in range(rounds + 1):                  # round 0 warms up (captum import, first renders)
        for name in (list(runs) if r % 2 else list(runs)[::-1]):
            s = run_episode(backend, driver, runs[name](), seed=EVAL_SEED_BASE, max_steps=steps, on_failure="reset")
            if r:
                fps[name].append(s.steps / s.wall_seconds)
    backend.close()
    shutil.rmtree(tmp, ignore_errors=True)
    plain = float(np.median(fps["drive (no video)"]))
    print(f"\nclosed loop, PilotNet ({checkpoint or 'untrained'}), dashcam, {vehicles} vehicles, {steps} steps a run, "
          f"median of {rounds} interleaved rounds")
    print(f"| {'command':34s} | {'loop FPS':>8s} | {'x plain':>7s} | {'ms / step':>9s} |")
    print(f"| {'-' * 34} | {'-' * 7}: | {'-' * 6}: | {'-' * 8}: |")
    for name, values in fps.items():
        f = float(np.median(values))
        print(f"| {name:34s} | {f:8.1f} | {f / plain:7.2f} | {1000 / f:9.1f} |")
    vbp = float(np.median(fps["drive --video --saliency vbp"]))
    print(f"drive --saliency vbp: {vbp:.1f} FPS, target >= 30 {'met' if vbp >= 30 else 'NOT met'}")


def main(argv=None) -> None:
    from e2e_course.learn.models import INPUT_SHAPE, PilotNet, VGG19Transfer
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--no-vgg-occlusion", action="store_true", help="leave out VGG-19 occlusion (~1 min a call)")
    p.add_argument("--checkpoint", help="a trained dashcam PilotNet for the closed loop (default: untrained)")
    p.add_argument("--loop-steps", type=int, default=150, help="steps per closed-loop run (15 per simulated second)")
    p.add_argument("--no-loop", action="store_true", help="leave out the closed-loop rows")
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
    if not a.no_loop:
        drive_loops(a.checkpoint, a.loop_steps, a.rounds)


if __name__ == "__main__":
    main()
