"""Raw against PNG-encoded frame shards, side by side in one run: bytes per frame, the training input
pipeline's frames/s on each, and both against PilotNet's training speed.

    nice python bench/storage.py [--frames 1500] [--batches 20] [--rounds 3]

Records the same frames twice (same seed): raw shards (memory-mapped arrays) and PNG shards
(one lossless PNG per frame), into temp folders. The input pipeline is what training runs:
read, augment, pre-process, batch (``make_loader``, batch 128, main process). Goal: PNG keeps
the pipeline at least 5x faster than PilotNet training, so compression never slows training.
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import torch


def pipeline_rate(data, batches: int) -> float:
    from e2e_course.data.augment import Augmenter
    from e2e_course.data.loader import make_loader
    from e2e_course.data.dataset import dataset_view, open_dataset
    ds = open_dataset(data)
    loader = make_loader(ds, augment=Augmenter.for_view(dataset_view(ds.manifest)), batch_size=128, seed=0)
    n, t0 = 0, time.perf_counter()
    for k, (x, _) in enumerate(loader):
        n += len(x)
        if k + 1 >= batches:
            break
    return n / (time.perf_counter() - t0)


def training_rate(batch: int = 128, steps: int = 8) -> float:
    from e2e_course.learn.models import build_model
    m = build_model("pilotnet").train()
    opt = torch.optim.Adam(m.parameters())
    x, y = torch.randn(batch, 3, 66, 200), torch.randn(batch, 2)
    for i in range(steps + 2):
        if i == 2:
            t0 = time.perf_counter()
        loss = torch.nn.functional.mse_loss(m(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return steps * batch / (time.perf_counter() - t0)


def main() -> None:
    from e2e_course.record.collect import collect
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1500)
    ap.add_argument("--batches", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="e2e-bench-storage-"))
    try:
        for enc in ("raw", "png"):
            collect(tmp / enc, frames=a.frames, seed=0, preset="laptop", frame_encoding=enc, progress=False)
        size = {enc: sum(p.stat().st_size for p in (tmp / enc / "shards").iterdir()) / a.frames for enc in ("raw", "png")}
        rates = {"raw": [], "png": [], "train": []}
        for r in range(a.rounds):
            for what in (("raw", "png", "train") if r % 2 == 0 else ("train", "png", "raw")):
                rates[what].append(training_rate() if what == "train" else pipeline_rate(tmp / what, a.batches))
        med = {k: statistics.median(v) for k, v in rates.items()}
        print(f"{a.frames} dashcam frames, PilotNet training (batch 128) {med['train']:.0f} frames/s, "
              f"torch threads {torch.get_num_threads()}")
        print("| shards | bytes / frame | x raw | input pipeline frames/s | x training |\n|---|---:|---:|---:|---:|")
        for enc in ("raw", "png"):
            print(f"| {enc} | {size[enc]:,.0f} | {size[enc] / size['raw']:.3f} | {med[enc]:.0f} | "
                  f"{med[enc] / med['train']:.1f} |")
        print(f"paper preset (85,000 frames): raw {85_000 * size['raw'] / 1e9:.2f} GB, "
              f"png {85_000 * size['png'] / 1e9:.2f} GB; goal png pipeline >= 5x training: "
              f"{'met' if med['png'] >= 5 * med['train'] else 'NOT met'}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
