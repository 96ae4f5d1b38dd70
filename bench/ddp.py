"""Distributed training on CPUs: the same PilotNet run with 1 and with 2 gloo processes (torchrun),
images per second and final losses side by side.

    nice python bench/ddp.py [--data runs/laptop/data] [--epochs 2] [--processes 2]

Both runs train on the same frames with the same seed and batch size; with 2 processes each
takes half of every batch (DistributedDataParallel averages the gradients), so the loss curves
should agree to within float rounding, and the speed-up shows what the second process buys on
this CPU. Run folders are temporary.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path


def child(data: str, out: str, epochs: int) -> None:
    import torch

    from e2e_course.learn.train import train
    torch.set_num_threads(1)
    train(data, "pilotnet", out, preset="laptop", epochs=epochs, patience=epochs + 1, progress=False, log=None)


def run(n: int, data: str, epochs: int) -> dict:
    out = Path(tempfile.mkdtemp(prefix="e2e-bench-ddp-")) / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={n}", __file__,
           "--child", data, str(out), str(epochs)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    history = json.loads((out / "history.json").read_text())["epochs"]
    return {"img_s": sum(h["images_per_s"] for h in history) / len(history), "train": history[-1]["train_loss"],
            "val": history[-1]["val_loss"]}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3], int(sys.argv[4]))
        return
    from e2e_course.notebook import ensure_data
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="dataset folder (default: the laptop preset's run folder)")
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--processes", type=int, default=2)
    a = ap.parse_args()
    data = str(a.data or ensure_data("laptop"))
    one, many = run(1, data, a.epochs), run(a.processes, data, a.epochs)
    print(f"PilotNet, {a.epochs} epochs, laptop preset sizes, 1 thread per process")
    print("| processes | images/s | x 1 | final train loss | final val loss |\n|---:|---:|---:|---:|---:|")
    for n, r in ((1, one), (a.processes, many)):
        print(f"| {n} | {r['img_s']:.0f} | {r['img_s'] / one['img_s']:.2f} | {r['train']:.5f} | {r['val']:.5f} |")


if __name__ == "__main__":
    main()
