"""``e2e-course dataset-info DIR``: counts, strategy mix, label histograms, balance report (notebook 01)."""
from __future__ import annotations


def add_arguments(p) -> None:
    p.add_argument("dir", help="dataset folder")


def run(args) -> int:
    import os
    import sys

    from ..data.summary import dataset_info
    text = dataset_info(args.dir)
    try:
        print(text, flush=True)
    except BrokenPipeError:          # `dataset-info DIR | head`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0
