"""The text ``e2e-course dataset-info`` prints: counts, strategy mix, label histograms and the balance
report of a recorded dataset (notebook 01)."""
from __future__ import annotations

import numpy as np

from .balance import dataset_balance_report
from .dataset import dataset_view, open_dataset, text_histogram


def dataset_info(root) -> str:
    """The text ``e2e-course dataset-info`` prints: counts, strategy mix, label histograms, balance."""
    ds = open_dataset(root)
    m, n = ds.manifest, len(ds)
    named = ", ".join(map(str, root)) if isinstance(root, (list, tuple)) else str(root)     # as the user gave it
    lines = [f"dataset {named}", f"  backend {m['backend']}, view {dataset_view(m)}, frame "
             f"{tuple(m['frame_shape'])} uint8, {n} frames in {len(m['episodes'])} episodes, {len(m['shards'])} shards",
             f"  collisions {m['collisions']}, unintended lane departures {m['unintended_lane_departures']}",
             "strategy mix:"]
    names, counts = np.unique(ds.strategies, return_counts=True) if n else ([], [])
    for name, c in zip(names, counts):
        lines.append(f"  {name:12s} {c:7d}  {100 * c / n:5.1f} %")
    if n:
        lines += ["steering (-100..100):", text_histogram(ds.controls[:, 0], np.linspace(-100, 100, 21)),
                  "throttle (-60..60):", text_histogram(ds.controls[:, 1], np.linspace(-60, 60, 13)),
                  "balance:", dataset_balance_report(ds)]
    return "\n".join(lines)
