"""Progress bars for every long loop: widgets in JupyterLab, text in a terminal (one rule for all)."""
from __future__ import annotations

from tqdm.auto import tqdm

# At most one refresh a second. Each widget refresh is a kernel message, and a client that reads a
# cell's messages only once the cell has finished (nbval in CI) loses them past ZeroMQ's queue of
# 1,000, the cell's final "idle" among them, and fails the cell.
REFRESH_S = 1.0


def progress_bar(iterable=None, **options) -> tqdm:
    """``tqdm.auto.tqdm(iterable, **options)`` refreshing at most every :data:`REFRESH_S` seconds."""
    return tqdm(iterable, **{"mininterval": REFRESH_S, **options})
