"""``e2e-course train``: train PilotNet or a transfer model on a dataset (notebook 03)."""
from __future__ import annotations

from ..learn.models import MODEL_KINDS
from .common import BATCH_SIZE, EPOCHS, LEARNING_RATE, LOADER_WORKERS, SEED, add_preset, add_progress


def add_arguments(p) -> None:
    p.description += (" Writes RUN_DIR/best.pt, last.pt, history.json and history.csv; --resume continues "
                      "an interrupted run.")
    p.add_argument("--data", required=True, metavar="DIR", action="append",
                   help="dataset folder (from `e2e-course collect`); repeat it, or use a glob such as "
                        "'runs/*/data', to train on several folders as one dataset")
    p.add_argument("--model", required=True, choices=MODEL_KINDS)
    p.add_argument("--out", required=True, metavar="RUN_DIR", help="run folder for checkpoints and history")
    add_preset(p)
    p.add_argument("--epochs", type=EPOCHS, help="maximum epochs (default: the preset's; paper 20)")
    p.add_argument("--batch-size", type=BATCH_SIZE, help="default: the preset's (paper 128)")
    p.add_argument("--resume", action="store_true", help="continue RUN_DIR/last.pt (model, optimizer, history)")
    p.add_argument("--weights", metavar="PATH", help="VGG-19 ImageNet state_dict file (default: torchvision's cache)")
    p.add_argument("--allow-random-init", action="store_true",
                   help="a transfer model without pretrained weights: random conv filters (tests only; loudly warned)")
    p.add_argument("--lr", type=LEARNING_RATE, default=1e-3, help="Adam learning rate (default 1e-3)")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--device", default="auto", help="auto (CUDA, then mps, then CPU), cpu, cuda, cuda:1, mps")
    p.add_argument("--cache-dir", metavar="DIR", help="feature cache of transfer models (default "
                                                       "$E2E_COURSE_CACHE/features or ~/.cache/e2e_course/features)")
    p.add_argument("--workers", type=LOADER_WORKERS, default=None,
                   help="data reader processes for training and validation (default: 4 with pinned memory on "
                        "CUDA, none elsewhere)")
    add_progress(p)


def run(args) -> int:
    import warnings

    from ..learn.train import train
    from ..learn.weights import RandomInitWarning
    warnings.simplefilter("always", RandomInitWarning)
    r = train(args.data, args.model, args.out, preset=args.preset, epochs=args.epochs, batch_size=args.batch_size,
              resume=args.resume, weights=args.weights, allow_random_init=args.allow_random_init, lr=args.lr,
              seed=args.seed, device=args.device, cache_dir=args.cache_dir, num_workers=args.workers,
              progress=not args.no_progress)
    s, t = r.best_rmse
    print(f"{r.model_kind}: {r.stopped}; best epoch {r.best_epoch}, val loss {r.best_val_loss:.4f} "
          f"(RMSE steering {s:.1f}/100, throttle {t:.1f}/60); {r.wall_seconds:.0f} s; best checkpoint {r.best_checkpoint}")
    return 1 if r.stopped == "non_finite_loss" else 0
