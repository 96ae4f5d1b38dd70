"""Frozen-backbone speed on CPU, side by side in one run (notebook 03: transfer learning).

For EfficientNet-Lite0's conv stack (stem + 16 MBConv blocks, :mod:`e2e_course.learn.backbones`)
and VGG-19's 16 convolutions (:func:`e2e_course.learn.models.vgg19_features`, torchvision's layout)
at the course's 66x200 input, in inference mode:

* feature-extraction throughput, images/s, one forward of a batch of 32 per round;
* batch-1 latency p50/p95 in ms, ``--latency-iters`` single-image forwards per round;

at 1 thread and at torch's default thread count. The two models alternate inside every round
(so drift from other work on the machine hits both), throughput is the median over rounds and
the latency percentiles pool every round's samples. The ratios say how many times faster
EfficientNet-Lite0 is. VGG-19 runs with random filters (its ImageNet file is not here);
EfficientNet-Lite0 uses the packaged ImageNet weights when installed, else random filters:
the speed of dense convolutions does not depend on the weight values.

    nice python bench/backbone.py [--rounds 5] [--batch 32] [--latency-iters 10] [--threads 1,default]
"""
from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from e2e_course.learn import backbones
from e2e_course.learn.models import vgg19_features

INPUT = (3, 66, 200)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def build_models() -> dict:
    """Name -> (module, how its weights were set)."""
    eff = backbones.EfficientNetLite0Features()
    try:
        weights = backbones.load_efficientnet_lite0(eff).identity
    except backbones.BackboneMissing:
        weights = backbones.random_init(eff, 0).identity
    vgg = vgg19_features().eval()
    for p in vgg.parameters():
        p.requires_grad_(False)
    return {"EfficientNet-Lite0": (eff, weights), "VGG-19 convs": (vgg, "random filters (timing only)")}


def _seconds(model, x) -> float:
    t = time.perf_counter()
    model(x)
    return time.perf_counter() - t


def measure(models: dict, threads: int, rounds: int, batch: int, latency_iters: int) -> dict:
    """Interleaved rounds at ``threads``; returns name -> (images/s, p50 ms, p95 ms)."""
    torch.set_num_threads(threads)
    gen = torch.Generator().manual_seed(0)
    xb, x1 = torch.randn(batch, *INPUT, generator=gen), torch.randn(1, *INPUT, generator=gen)
    rates = {n: [] for n in models}
    lat = {n: [] for n in models}
    with torch.inference_mode():
        for model, _ in models.values():   # warm-up: allocator, kernels, thread pool
            model(xb), model(x1)
        for _ in range(rounds):
            for name, (model, _) in models.items():
                rates[name].append(batch / _seconds(model, xb))
                lat[name] += [_seconds(model, x1) * 1e3 for _ in range(latency_iters)]
    return {n: (float(np.median(rates[n])), float(np.percentile(lat[n], 50)), float(np.percentile(lat[n], 95)))
            for n in models}


def table(results: dict, batch: int) -> str:
    head = f"{'threads':>7}  {'backbone':<18} {f'img/s @{batch}':>11} {'b1 p50 ms':>10} {'b1 p95 ms':>10}"
    lines = [head, "-" * len(head)]
    for threads, res in results.items():
        for name, (rate, p50, p95) in res.items():
            lines.append(f"{threads:>7}  {name:<18} {rate:>11.1f} {p50:>10.2f} {p95:>10.2f}")
        (er, e50, e95), (vr, v50, v95) = res["EfficientNet-Lite0"], res["VGG-19 convs"]
        lines.append(f"{threads:>7}  {'Lite0 x faster':<18} {er / vr:>10.1f}x {v50 / e50:>9.1f}x {v95 / e95:>9.1f}x")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--latency-iters", type=int, default=10, help="batch-1 forwards per model per round")
    ap.add_argument("--threads", default="1,default", help="comma list; 'default' = torch's own count")
    args = ap.parse_args(argv)
    default = torch.get_num_threads()
    counts = [default if t == "default" else int(t) for t in args.threads.split(",")]
    models = build_models()
    print(f"CPU: {cpu_model()}; torch {torch.__version__}; default threads {default}; input {INPUT}")
    for name, (m, weights) in models.items():
        with torch.inference_mode():
            shape = tuple(m(torch.zeros(1, *INPUT)).shape[1:])
        print(f"  {name}: {sum(p.numel() for p in m.parameters()):,} parameters, features {shape}, weights {weights}")
    results = {}
    for n in counts:
        results[n] = measure(models, n, args.rounds, args.batch, args.latency_iters)
    torch.set_num_threads(default)
    print(f"{args.rounds} interleaved rounds; throughput = median over rounds, latency = "
          f"percentiles of {args.rounds * args.latency_iters} batch-1 forwards")
    print(table(results, args.batch))


if __name__ == "__main__":
    main()
