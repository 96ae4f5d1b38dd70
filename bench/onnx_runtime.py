"""Could ONNX Runtime lower a model's CPU floor? The driving forward in torch against the same
network exported to ONNX and run by ONNX Runtime (float, and int8 weights by dynamic quantisation),
side by side in one run (why ``ONNX_RUNTIME_MODELS`` lists a model).

    python bench/onnx_runtime.py [--run runs/laptop] [--rounds 15]

For PilotNet and EfficientNet-Lite0 on 1 CPU thread (as the benchmark's workers run), at K = 1
and 4 frames a forward: milliseconds per frame (medians of interleaved rounds), the speed-up over
torch, the largest difference of the normalised outputs from torch's on dashcam frames, and the
export's own time. ``--run`` takes ``<run>/<kind>/best.pt``; otherwise a tiny checkpoint is
trained on the sample dataset (speed does not depend on how well it drives).
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from e2e_course.data.preprocess import preprocess
from e2e_course.drive.backends import make_backend
from e2e_course.drive.drivers.model import ModelDriver
from e2e_course.learn.onnx_runtime import INPUT_NAME, export_onnx
from e2e_course.presets import get_preset
from e2e_course.report.figures import display_name
from e2e_course.sim.scenarios import LEVELS, level_scenario

from suite import KINDS, checkpoint


LAPTOP = get_preset("laptop")


def sessions(model: torch.nn.Module, x: torch.Tensor) -> tuple[dict, float]:
    """ONNX Runtime sessions (float, int8) of ``model`` and the export's seconds."""
    import onnxruntime as ort
    from onnxruntime.quantization import QuantType, quantize_dynamic
    t0 = time.perf_counter()
    graph = export_onnx(model, x)
    export_s = time.perf_counter() - t0
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "float.onnx").write_bytes(graph)
        quantize_dynamic(Path(tmp) / "float.onnx", Path(tmp) / "int8.onnx", weight_type=QuantType.QUInt8)
        return {name: ort.InferenceSession(str(Path(tmp) / f"{name}.onnx"), options,
                                           providers=["CPUExecutionProvider"]) for name in ("float", "int8")}, export_s


def per_frame_ms(run, x) -> float:
    t0 = time.perf_counter()
    run(x)
    return (time.perf_counter() - t0) * 1000.0 / len(x)


def measure(kind: str, ckpt: Path, frames: list, rounds: int) -> dict:
    driver = ModelDriver(ckpt, cpu_threads=1, onnx_runtime=False)
    if kind == "efficientnet_lite0":         # torch's faster layout for it (what the benchmark used before)
        driver.model.to(memory_format=torch.channels_last)
    x = torch.stack([preprocess(f, driver.config) for f in frames])
    onnx, export_s = sessions(driver.model, x[:2])
    runs = {"torch": lambda b: driver.model(b).numpy(),
            **{f"ORT {n}": (lambda b, s=s: s.run(None, {INPUT_NAME: b.numpy()})[0]) for n, s in onnx.items()}}
    with torch.inference_mode():
        ref = runs["torch"](x)
        diff = {n: float(np.abs(r(x) - ref).max()) for n, r in runs.items()}
        times = {}
        for k in (1, 4):
            for i in range(rounds):
                for name in list(runs) if i % 2 == 0 else list(runs)[::-1]:
                    times.setdefault((name, k), []).append(per_frame_ms(runs[name], x[:k]))
    return {"kind": kind, "export_s": export_s, "diff": diff,
            "ms": {key: statistics.median(v) for key, v in times.items()}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--run", type=Path, default=None, help="a run folder with <kind>/best.pt")
    p.add_argument("--rounds", type=int, default=15, help="interleaved rounds (default 15)")
    args = p.parse_args()
    torch.set_num_threads(1)
    scenario = level_scenario("cruise", LAPTOP.vehicles_count, LAPTOP.eval_seconds)
    backend = make_backend("highway", scenario=scenario, view="dashcam")
    frames = [backend.reset(seed=s).frame for s in LEVELS["cruise"].seeds(4)]
    backend.close()
    cpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    cpu = next((line.split(":", 1)[1].strip() for line in cpu.splitlines() if line.startswith("Model name")), "?")
    print(f"CPU {cpu}; 1 thread; medians of {args.rounds} interleaved rounds; dashcam frames of the cruise level")
    with tempfile.TemporaryDirectory() as scratch:
        results = [measure(kind, checkpoint(kind, args.run, Path(scratch)), frames, args.rounds) for kind in KINDS]
    print("\n| model | runtime | K=1 ms/frame | K=4 ms/frame | speed-up over torch (K=1, K=4) | "
          "max output difference from torch | export s |")
    print("|---|---|---|---|---|---|---|")
    for r in results:
        for name in ("torch", "ORT float", "ORT int8"):
            t1, t4 = r["ms"][(name, 1)], r["ms"][(name, 4)]
            up = f"{r['ms'][('torch', 1)] / t1:.2f}x, {r['ms'][('torch', 4)] / t4:.2f}x"
            print(f"| {display_name(r['kind'])} | {name} | {t1:.1f} | {t4:.1f} | {up} | {r['diff'][name]:.1e} | "
                  f"{r['export_s']:.0f} |" if name != "torch" else
                  f"| {display_name(r['kind'])} | torch | {t1:.1f} | {t4:.1f} | 1.00x, 1.00x | 0 | |")


if __name__ == "__main__":
    main()
