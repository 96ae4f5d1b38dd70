"""``e2e-course fetch-weights``: download VGG-19 ImageNet weights ahead of an offline workshop."""
from __future__ import annotations

from ..weights import WeightsError, WeightsMissing

USER_ERRORS = (WeightsMissing, WeightsError)


def run(args) -> int:
    from ..weights import cache_path, fetch_weights
    dest = args.dest or cache_path()
    if dest == cache_path() and cache_path().is_file():
        print(f"already cached: {dest}")
        return 0
    path = fetch_weights(args.dest, timeout=args.timeout, progress=not args.no_progress)
    print(f"VGG-19 ImageNet weights saved to {path}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("fetch-weights", help="download VGG-19 ImageNet weights into torchvision's cache",
                              description="Download torchvision's VGG19_Weights.IMAGENET1K_V1 (548 MB) into "
                                          "$TORCH_HOME/hub/checkpoints, where `e2e-course train --model vgg19` "
                                          "finds them offline. Copy that folder to machines without internet.")
    p.add_argument("--dest", metavar="PATH", help="write the file here instead (then pass it as --weights PATH)")
    p.add_argument("--timeout", type=float, default=30.0, help="network timeout in seconds")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)
