"""Training on GPUs: PilotNet and a transfer model's head, one epoch each with 1 and 2 processes
(torchrun, NCCL), images per second and loss agreement side by side.

    python bench/gpu.py [--data runs/quick/data] [--preset quick] [--transfer efficientnet_lite0]
                        [--allow-random-init]

Each run trains the same frames with the same seed and batch size; with 2 processes each takes
half of every batch on its own GPU, so the losses of the two runs should agree to float rounding
(the table gives the relative difference) and the images per second show what the second GPU
buys. The transfer model trains its head on cached frozen-backbone features: the cache is built
once, before the timed runs, and its build time is printed on its own. Two processes need two
GPUs (NCCL puts one process on each); with one GPU the 2-process rows are left out and the
table says so. Without a CUDA GPU the script says so in one line and exits.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path


def child(argv: list) -> None:
    """One torchrun process: train ``model`` for one epoch (what :func:`run` starts)."""
    model, data, out, cache, preset, random_init = argv
    from e2e_course.learn.train import train
    train(data, model, out, preset=preset, epochs=1, patience=2, cache_dir=cache, progress=False, log=None,
          allow_random_init=random_init == "1")


def run(n: int, model: str, data: str, cache: str, args) -> dict:
    out = Path(tempfile.mkdtemp(prefix="e2e-bench-gpu-")) / model
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={n}", __file__,
           "--child", model, data, str(out), cache, args.preset, "1" if args.allow_random_init else "0"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"bench/gpu.py: {model} with {n} process(es) failed: {tail}")
    history = json.loads((out / "history.json").read_text())
    row = history["epochs"][-1]
    return {"img_s": row["images_per_s"], "train": row["train_loss"], "val": row["val_loss"],
            "features_s": history["info"].get("feature_seconds") or 0.0, "device": history["info"]["device"]}


def table(results: dict, gpus: int) -> None:
    print("| model | processes | images/s | x 1 process | train loss | val loss | train loss vs 1 | val loss vs 1 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for model, rows in results.items():
        one = rows[1]
        for n, r in rows.items():
            d_train = abs(r["train"] - one["train"]) / max(abs(one["train"]), 1e-12)
            d_val = abs(r["val"] - one["val"]) / max(abs(one["val"]), 1e-12)
            print(f"| {model} | {n} | {r['img_s']:.0f} | {r['img_s'] / one['img_s']:.2f} | {r['train']:.5f} | "
                  f"{r['val']:.5f} | {d_train:.1e} | {d_val:.1e} |")
    if gpus < 2:
        print(f"2 processes need 2 GPUs (one NCCL process per GPU); {gpus} here: those rows are left out")


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2:])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="dataset folder (default: the preset's run folder, recorded if missing)")
    ap.add_argument("--preset", default="quick", help="sizes: batch, frame caps (default quick)")
    ap.add_argument("--transfer", default="efficientnet_lite0", choices=["efficientnet_lite0", "vgg19"])
    ap.add_argument("--allow-random-init", action="store_true",
                    help="the transfer model with random filters where its ImageNet weights are not at hand")
    args = ap.parse_args()
    import torch
    if not torch.cuda.is_available():
        raise SystemExit("bench/gpu.py: no CUDA GPU here (torch.cuda.is_available() is False); nothing measured")
    from e2e_course.notebook import ensure_data
    data = str(args.data or ensure_data(args.preset))
    gpus = torch.cuda.device_count()
    cache = tempfile.mkdtemp(prefix="e2e-bench-gpu-cache-")
    warm = run(1, args.transfer, data, cache, args)            # builds the feature cache; not in the table
    print(f"{torch.cuda.get_device_name(0)} x {gpus}, torch {torch.__version__}, preset {args.preset}, one epoch; "
          f"{args.transfer} feature cache built in {warm['features_s']:.1f} s")
    processes = (1, 2) if gpus >= 2 else (1,)
    results = {m: {n: run(n, m, data, cache, args) for n in processes} for m in ("pilotnet", args.transfer)}
    table(results, gpus)


if __name__ == "__main__":
    main()
