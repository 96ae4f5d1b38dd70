"""Is training ever input-bound? Data pipeline vs PilotNet training throughput, one run.

    python bench/data.py [--data datasets/sample] [--frames 2000] [--batches 20] [--workers 0]

Pipeline = read from the memory-mapped shards + augment (flip, darken) + preprocess + batch,
through :func:`e2e_course.data.loader.make_loader`. Training = PilotNet forward + backward + Adam
step on batches of the same size. Also preprocess latency per frame (p50, p95).
Target: the pipeline at least 5x faster than training, so training is never input-bound.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from e2e_course.data.augment import Augmenter
from e2e_course.data.balance import balance_dataset
from e2e_course.data.loader import LoaderSettings, make_loader
from e2e_course.data.dataset import open_dataset
from e2e_course.data.preprocess import config_for_dataset, preprocess

try:
    from e2e_course.learn.models import PilotNet
except ImportError:        # models.py not there yet: the same shape inline
    from torch import nn

    def PilotNet():
        layers, c = [], 3
        for out, k, s in [(24, 5, 2), (36, 5, 2), (48, 5, 2), (64, 3, 1), (64, 3, 1)]:
            layers += [nn.Conv2d(c, out, k, stride=s), nn.ELU()]
            c = out
        return nn.Sequential(*layers, nn.Flatten(), nn.Linear(64 * 18, 100), nn.ELU(), nn.Linear(100, 50),
                             nn.ELU(), nn.Linear(50, 10), nn.ELU(), nn.Linear(10, 2))


def synthetic_dataset(root: Path, frames: int):
    """Random-pixel highway-shaped frames written with the real recorder."""
    from e2e_course.drive.backends.base import DrivingStatus, Observation
    from e2e_course.controls import Controls
    from e2e_course.drive.drivers.base import DriverOutput
    from e2e_course.drive.loop import EpisodeSummary
    from e2e_course.record.recorder import DatasetRecorder

    rng = np.random.default_rng(0)
    rec = DatasetRecorder(root, (66, 232, 3), "highway", fps=15.0, flush_seconds=60)
    per_episode = 200
    for ep in range(int(np.ceil(frames / per_episode))):
        obs = Observation(rng.integers(0, 256, (66, 232, 3), dtype=np.uint8), DrivingStatus())
        rec.episode_start(EpisodeSummary(ep, ep), obs)
        for t in range(min(per_episode, frames - ep * per_episode)):
            nxt = Observation(rng.integers(0, 256, (66, 232, 3), dtype=np.uint8), DrivingStatus(time=t / 15))
            out = DriverOutput(Controls(float(rng.normal(0, 25)) if t % 3 else 0.0, 20.0))
            rec.step(obs, out, nxt)
            obs = nxt
        rec.episode_end(None)
    return open_dataset(root)


def pipeline_rate(ds, batches: int, batch_size: int, workers: int) -> float:
    idx, _ = balance_dataset(ds, seed=0)
    loader = make_loader(ds, idx, augment=Augmenter(), batch_size=batch_size,
                         settings=LoaderSettings(num_workers=workers, persistent_workers=workers > 0))
    it = iter(loader)
    next(it)                                        # worker start-up is not throughput
    n, t0 = 0, time.perf_counter()
    while n < batches:
        try:
            x, _ = next(it)
        except StopIteration:
            it = iter(loader)
            continue
        n += 1
    return n * batch_size / (time.perf_counter() - t0)


def training_rate(batches: int, batch_size: int) -> float:
    model = PilotNet()
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    x, y = torch.randn(batch_size, 3, 66, 200), torch.randn(batch_size, 2)
    for i in range(batches + 2):
        if i == 2:
            t0 = time.perf_counter()
        opt.zero_grad()
        loss = torch.nn.functional.mse_loss(model(x), y)
        loss.backward()
        opt.step()
    return batches * batch_size / (time.perf_counter() - t0)


def preprocess_latency(ds, n: int = 1000) -> tuple[float, float]:
    config = config_for_dataset(ds)
    frames = ds.frames_at(np.arange(min(n, len(ds))))
    ms = []
    for i in range(n):
        f = frames[i % len(frames)]
        t0 = time.perf_counter()
        preprocess(f, config)
        ms.append((time.perf_counter() - t0) * 1000)
    return float(np.percentile(ms, 50)), float(np.percentile(ms, 95))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="a dataset folder (default: a synthetic one in a temp folder)")
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--batches", type=int, default=20)
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--workers", type=int, default=0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        ds = open_dataset(args.data) if args.data else synthetic_dataset(Path(tmp) / "ds", args.frames)
        data = pipeline_rate(ds, args.batches, args.batch_size, args.workers)
        train = training_rate(max(3, args.batches // 4), args.batch_size)
        p50, p95 = preprocess_latency(ds)
    print(f"dataset: {args.data or f'synthetic, {args.frames} frames'} | batch {args.batch_size} | "
          f"workers {args.workers} | torch threads {torch.get_num_threads()}")
    print(f"{'measure':44}{'value':>12}")
    print(f"{'data pipeline (read+augment+preprocess+batch)':44}{data:9.0f} img/s")
    print(f"{'PilotNet training (fwd+bwd+Adam)':44}{train:9.0f} img/s")
    print(f"{'ratio pipeline / training (target >= 5)':44}{data / train:10.1f} x")
    print(f"{'preprocess latency per frame p50':44}{p50:10.3f} ms")
    print(f"{'preprocess latency per frame p95':44}{p95:10.3f} ms")


if __name__ == "__main__":
    main()
