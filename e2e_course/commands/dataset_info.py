"""``e2e-course dataset-info DIR``: counts, strategy mix, label histograms, balance report (notebook 01)."""
from __future__ import annotations


def add_arguments(p) -> None:
    p.add_argument("dir", help="dataset folder")


def run(args) -> int:
    from ..data.summary import dataset_info
    print(dataset_info(args.dir))
    return 0
