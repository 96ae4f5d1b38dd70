"""Training speed, side by side in one run (notebook 03 quotes it).

1. PilotNet training throughput: the model step alone (random batches) and train() end to end
   (data pipeline included).
2. A transfer model's head for the same epochs and frames: rerunning the frozen backbone every
   epoch against cached features (cold = the one-time cache build of every augmentation
   variant included; warm = cache hit).

    nice python bench/train.py [--model efficientnet_lite0|vgg19] [--data DIR] [--frames N] [--epochs 5]

Uses datasets/sample when present, else a synthetic dataset in a temp folder. EfficientNet-Lite0
runs with its packaged ImageNet weights; VGG-19 with random filters where its weights are not
present (speed does not depend on the weight values).
"""
from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch


def synthetic_dataset(root: Path, frames: int) -> Path:
    from e2e_course.drive.backends.base import DrivingStatus, Observation
    from e2e_course.controls import Controls
    from e2e_course.drive.drivers.base import Driver, DriverOutput
    from e2e_course.drive.loop import run_episode
    from e2e_course.record.recorder import DatasetRecorder

    class Noise:
        name, frame_shape, fps = "highway", (66, 232, 3), 15.0

        def reset(self, seed=None):
            self.rng = np.random.default_rng(seed)
            return self.step(None)

        def step(self, controls):
            return Observation(self.rng.integers(0, 256, self.frame_shape, dtype=np.uint8),
                               DrivingStatus(extra={"label": (float(self.rng.uniform(-60, 60)), 20.0)}))

        def close(self):
            pass

    class Label(Driver):
        def act(self, obs):
            return DriverOutput(Controls(*obs.status.extra["label"]))

    rec = DatasetRecorder(root, Noise.frame_shape, "highway", Noise.fps)
    per = max(1, frames // 6)
    for e in range(6):
        run_episode(Noise(), Label(), [rec], seed=e, episode=e, max_steps=per)
    rec.close()
    return root


def pilotnet_step_rate(device, batch=128, steps=10) -> float:
    from e2e_course.learn.models import build_model
    m = build_model("pilotnet").to(device).train()
    opt = torch.optim.Adam(m.parameters())
    x, y = torch.randn(batch, 3, 66, 200, device=device), torch.randn(batch, 2, device=device)
    for i in range(steps + 2):
        if i == 2:
            if device.type == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
        loss = torch.nn.functional.mse_loss(m(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return steps * batch / (time.perf_counter() - t0)


def main(argv=None) -> None:
    from e2e_course.learn.device import pick_device
    from e2e_course.report.figures import display_name
    from e2e_course.learn.train import train
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", help="dataset folder (default datasets/sample, else synthetic)")
    p.add_argument("--frames", type=int, help="cap on training frames (validation: a quarter); default all")
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--device")
    p.add_argument("--model", default="efficientnet_lite0", choices=["efficientnet_lite0", "vgg19"])
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    dev = pick_device(a.device)
    tmp = Path(tempfile.mkdtemp(prefix="e2e-bench-"))
    sample = Path(__file__).resolve().parents[1] / "datasets" / "sample"
    data = Path(a.data) if a.data else sample if (sample / "manifest.json").exists() else \
        synthetic_dataset(tmp / "data", int((a.frames or 96) * 1.5))
    common = dict(preset="quick", epochs=a.epochs, batch_size=a.batch_size, patience=a.epochs + 1,
                  train_frames=a.frames or 10**9, val_frames=max(8, a.frames // 4) if a.frames else 10**9,
                  balance=None,
                  device=dev, progress=False, log=None)
    print(f"data: {data} | device: {dev} | torch threads: {torch.get_num_threads()} | "
          f"{a.epochs} epochs, batch {a.batch_size}")

    rows = []
    rate = pilotnet_step_rate(dev)
    rows.append(("PilotNet model step (batch 128, random tensors)", None, rate))
    r = train(data, "pilotnet", tmp / "pilotnet", **common)
    pn = np.median([h["images_per_s"] for h in r.history])
    rows.append(("PilotNet train() end to end (data pipeline incl.)", sum(h["train_seconds"] for h in r.history), pn))

    kw = dict(common, allow_random_init=True, cache_dir=tmp / "cache")
    name = display_name(a.model)
    t0 = time.perf_counter()
    rerun = train(data, a.model, tmp / "rerun", feature_cache=False, **kw)
    t_rerun = time.perf_counter() - t0
    t0 = time.perf_counter()
    cold = train(data, a.model, tmp / "cold", **kw)
    t_cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    warm = train(data, a.model, tmp / "warm", **kw)
    t_warm = time.perf_counter() - t0
    n = rerun.info["train_frames"] + rerun.info["val_frames"]   # frames through the model per epoch
    print(f"frames: {rerun.info['train_frames']} train, {rerun.info['val_frames']} validation "
          "(flip, dark and flip+dark variants cached for the train frames)")
    ep = lambda res: sum(h["train_seconds"] + h["val_seconds"] for h in res.history)  # noqa: E731
    rows += [(f"{name} head, frozen backbone rerun every epoch ({a.epochs} epochs)", t_rerun,
              n * a.epochs / ep(rerun)),
             (f"{name} head, cached features, cold (build {cold.feature_seconds:.1f} s + epochs)", t_cold,
              n * a.epochs / ep(cold)),
             (f"{name} head, cached features, warm (cache hit)", t_warm, n * a.epochs / ep(warm))]

    print(f"\n{'what (transfer images/s: train + validation frames per epoch time)':68} {'seconds':>9} {'images/s':>10}")
    for name, s, ips in rows:
        print(f"{name:68} {'' if s is None else f'{s:9.1f}':>9} {ips:10.0f}")
    per_rerun, per_head = ep(rerun) / a.epochs, ep(warm) / a.epochs
    print(f"\nwall time incl. set-up: rerun / cached warm = {t_rerun / t_warm:.1f}x, "
          f"rerun / cached cold = {t_rerun / t_cold:.1f}x")
    print(f"epoch time only:        rerun {per_rerun:.2f} s / cached {per_head:.3f} s = {per_rerun / per_head:.0f}x")
    build = cold.feature_seconds
    for e in (a.epochs, 20):
        print(f"{e:2d} epochs (cold cache, from the per-epoch times): rerun {e * per_rerun:.1f} s vs "
              f"build {build:.1f} s + {e * per_head:.1f} s = {e * per_rerun / (build + e * per_head):.1f}x")
    print(f"PilotNet end to end / model step: {pn / rate:.2f} (input pipeline share)")


if __name__ == "__main__":
    main()
