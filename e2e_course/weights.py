"""ImageNet weights for the VGG-19 conv layers (notebook 03).

Where they come from, in order: an explicit file (``--weights PATH``), else torchvision's
cache for ``VGG19_Weights.IMAGENET1K_V1`` (``$TORCH_HOME/hub/checkpoints/vgg19-dcbb9e9d.pth``,
filled by ``e2e-course fetch-weights`` on a machine with internet). If neither exists,
:class:`WeightsMissing` is raised: random conv filters would make the transfer experiment
meaningless, so ``allow_random_init=True`` must be asked for, and it warns loudly.
"""
from __future__ import annotations

import hashlib
import os
import sys
import urllib.error
import urllib.request
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn

from .errors import CourseError
from .files import atomic_write_bytes

WEIGHTS_NAME = "VGG19_Weights.IMAGENET1K_V1"


class WeightsMissing(CourseError, RuntimeError):
    """No ImageNet weights available (offline, nothing cached, no ``--weights`` given)."""


class WeightsError(CourseError, ValueError):
    """A weights file that cannot be read or does not fit VGG-19's conv layers."""


class RandomInitWarning(UserWarning):
    """VGG-19 runs with random conv filters: results say nothing about transfer learning."""


@dataclass(frozen=True)
class WeightsInfo:
    source: str          # "file", "torchvision-cache" or "random-init"
    identity: str        # goes into the feature-cache key and the checkpoint
    path: str | None = None
    pretrained: bool = True

    def to_dict(self) -> dict:
        return asdict(self)


def weights_url() -> str:
    from torchvision.models import VGG19_Weights
    return VGG19_Weights.IMAGENET1K_V1.url


def cache_path() -> Path:
    """Where torchvision keeps the downloaded file (honours ``$TORCH_HOME``)."""
    return Path(torch.hub.get_dir()) / "checkpoints" / os.path.basename(weights_url())


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def _features_state(raw, path: Path, expected: dict) -> dict:
    """Pick the conv weights out of a torchvision VGG-19 state_dict (or a features-only one)."""
    if not isinstance(raw, dict) or not all(isinstance(v, torch.Tensor) for v in raw.values()):
        raise WeightsError(f"{path}: not a state_dict (expected a dict of tensors, got {type(raw).__name__})")
    state = {k[len("features."):]: v for k, v in raw.items() if k.startswith("features.")} or dict(raw)
    missing = sorted(set(expected) - set(state))
    if missing:
        raise WeightsError(f"{path}: not VGG-19 conv weights; missing keys features.{missing[0]}"
                           f"{f' (+{len(missing) - 1} more)' if len(missing) > 1 else ''}")
    for k, ref in expected.items():
        if tuple(state[k].shape) != tuple(ref.shape):
            raise WeightsError(f"{path}: key features.{k} has shape {tuple(state[k].shape)}, "
                               f"VGG-19 needs {tuple(ref.shape)}")
    return {k: state[k] for k in expected}


def load_file(features: nn.Module, path: str | os.PathLike, source: str = "file") -> WeightsInfo:
    """Load conv weights from a state_dict file into ``features`` (torch.load, weights_only)."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: weights file not found")
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise WeightsError(f"{path}: cannot read weights ({type(exc).__name__}: "
                           f"{(str(exc).split('. ')[0].splitlines() or [''])[0]})") from None
    features.load_state_dict(_features_state(raw, path, features.state_dict()))
    return WeightsInfo(source, f"{source}:sha256:{_sha256(path)[:16]}", str(path), True)


def random_init(features: nn.Module, seed: int = 0) -> WeightsInfo:
    """Deterministic random conv filters (same seed, same filters, so caches stay valid)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        for m in features.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                nn.init.zeros_(m.bias)
    return WeightsInfo("random-init", f"random-init:seed={seed}", None, False)


MISSING_HELP = ("ImageNet weights for VGG-19 ({name}) are not available: no --weights PATH given and "
                "nothing at {cache}. On a machine with internet run `e2e-course fetch-weights` (or set "
                "TORCH_HOME to a folder holding hub/checkpoints/{file}), or pass --weights PATH. "
                "Only for tests: --allow-random-init (the transfer result is then meaningless).")


def load_vgg19_weights(model, path: str | os.PathLike | None = None, allow_random_init: bool = False,
                       seed: int = 0) -> WeightsInfo:
    """Fill ``model.features`` (a :class:`~e2e_course.models.VGG19Transfer` or its conv stack)
    with ImageNet weights from ``path`` or torchvision's cache; see the module docstring."""
    features = getattr(model, "features", model)
    if path is not None:
        return load_file(features, path, "file")
    cached = cache_path()
    if cached.is_file():
        return load_file(features, cached, "torchvision-cache")
    if not allow_random_init:
        raise WeightsMissing(MISSING_HELP.format(name=WEIGHTS_NAME, cache=cached, file=cached.name))
    msg = (f"RANDOM VGG-19 CONV WEIGHTS: ImageNet weights not found ({cached}); continuing with "
           f"random filters (seed {seed}) because allow_random_init=True. This tests the code path "
           "only; the frozen features carry no ImageNet knowledge.")
    warnings.warn(msg, RandomInitWarning, stacklevel=2)
    return random_init(features, seed)


def fetch_weights(dest: str | os.PathLike | None = None, timeout: float = 30.0, progress: bool = True) -> Path:
    """Download the ImageNet VGG-19 weights into torchvision's cache (or ``dest``), check the
    sha256 prefix in the file name, write atomically. Returns the path."""
    url = weights_url()
    dest = Path(dest) if dest is not None else cache_path()
    if dest.is_file():
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    prefix = os.path.basename(url).split("-")[-1].split(".")[0]   # torchvision names files NAME-SHA256PREFIX.pth
    try:
        response = urllib.request.urlopen(url, timeout=timeout)
    except (urllib.error.URLError, OSError) as exc:
        raise WeightsMissing(f"cannot download {url} ({getattr(exc, 'reason', exc)}): no network? "
                             f"Run `e2e-course fetch-weights` where there is internet and copy the file to "
                             f"{dest}, or pass --weights PATH") from None
    total = int(response.headers.get("Content-Length") or 0)

    def write(f):
        from tqdm import tqdm
        h = hashlib.sha256()
        with response, tqdm(total=total or None, unit="B", unit_scale=True, disable=not progress,
                            desc=dest.name, file=sys.stderr) as bar:
            for block in iter(lambda: response.read(1 << 20), b""):
                f.write(block)
                h.update(block)
                bar.update(len(block))
        if not h.hexdigest().startswith(prefix):
            raise WeightsError(f"{url}: downloaded file's sha256 does not start with {prefix}; not kept")

    try:
        atomic_write_bytes(dest, write)
    except (urllib.error.URLError, OSError) as exc:
        raise WeightsMissing(f"download of {url} failed ({exc}); nothing was kept") from None
    return dest
