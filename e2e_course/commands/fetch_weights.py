"""``e2e-course fetch-weights``: download VGG-19 ImageNet weights ahead of an offline workshop (notebook 03)."""
from __future__ import annotations

from .common import add_progress


def add_arguments(p) -> None:
    p.description = ("Download torchvision's VGG19_Weights.IMAGENET1K_V1 (548 MB) into $TORCH_HOME/hub/checkpoints, "
                     "where `e2e-course train --model vgg19` finds them offline. Copy that folder to machines "
                     "without internet.")
    p.add_argument("--dest", metavar="PATH", help="write the file here instead (then pass it as --weights PATH)")
    add_progress(p)


def run(args) -> int:
    from ..learn.weights import cache_path, fetch_weights
    dest = args.dest or cache_path()
    if dest == cache_path() and cache_path().is_file():
        print(f"already cached: {dest}")
        return 0
    path = fetch_weights(args.dest, progress=not args.no_progress)
    print(f"VGG-19 ImageNet weights saved to {path}")
    return 0
