"""The networks (notebook 03): PilotNet from scratch against transfer models, a frozen
ImageNet backbone with a new head: VGG-19 (the paper's) and EfficientNet-Lite0 (its weights
install with pip, so transfer works offline).

All take the pre-processed input (3, 66, 200) and predict 2 numbers, steering/100 and
throttle/60 (see :meth:`e2e_course.Controls.normalized`).
"""
from __future__ import annotations

import torch
from torch import nn

from ..errors import CourseError
from .backbones import EfficientNetLite0Features

MODEL_KINDS = ("pilotnet", "vgg19", "efficientnet_lite0")
TRANSFER_KINDS = ("vgg19", "efficientnet_lite0")
# How the course names them in figures and tables (notebook 03).
DISPLAY_NAMES = {"pilotnet": "PilotNet", "vgg19": "VGG-19", "efficientnet_lite0": "EfficientNet-Lite0"}
INPUT_SHAPE = (3, 66, 200)
ACTIVATIONS = {"relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}


class ModelError(CourseError, ValueError):
    """An unknown model kind or a bad model setting."""


def _activation(name: str) -> nn.Module:
    if name not in ACTIVATIONS:
        raise ModelError(f"activation {name!r} unknown; expected one of {', '.join(ACTIVATIONS)}")
    return ACTIVATIONS[name]()


class PilotNet(nn.Module):
    """NVIDIA PilotNet (Bojarski et al. 2016, arXiv 1604.07316) with 2 outputs.

    Normalisation, conv 24/36/48 (5x5, stride 2), conv 64/64 (3x3), FC 100/50/10, then
    2 outputs. About 252k parameters at 66x200. Deviations from the 2016 paper, all settable:

    * ``activation`` (default ``"elu"``; the 2016 paper does not name one, peers use ELU);
    * ``dropout`` before each hidden FC layer (default 0: the original has none);
    * ``normalize``: the original's normalisation layer is a fixed affine map. Our
      ``preprocess`` already scales the input, so the default ``"batchnorm"`` is a
      BatchNorm over the 3 input channels (6 weights) that evens out the much smaller spread
      of the U and V channels; ``"none"`` trusts the pre-processing alone.
    """

    def __init__(self, activation: str = "elu", dropout: float = 0.0, normalize: str = "batchnorm",
                 input_shape=INPUT_SHAPE):
        super().__init__()
        if normalize not in ("batchnorm", "none"):
            raise ModelError(f"normalize {normalize!r} unknown; expected 'batchnorm' or 'none'")
        if not 0.0 <= dropout < 1.0:
            raise ModelError(f"dropout must lie in [0, 1), got {dropout}")
        self.config = {"activation": activation, "dropout": float(dropout), "normalize": normalize,
                       "input_shape": list(input_shape)}
        self.norm = nn.BatchNorm2d(input_shape[0]) if normalize == "batchnorm" else nn.Identity()
        layers, c = [], input_shape[0]
        for out, k, s in [(24, 5, 2), (36, 5, 2), (48, 5, 2), (64, 3, 1), (64, 3, 1)]:
            layers += [nn.Conv2d(c, out, k, stride=s), _activation(activation)]
            c = out
        self.conv = nn.Sequential(*layers)
        with torch.no_grad():
            flat = self.conv(torch.zeros(1, *input_shape)).numel()
        fc = []
        for n_in, n_out in [(flat, 100), (100, 50), (50, 10)]:
            fc += ([nn.Dropout(dropout)] if dropout else []) + [nn.Linear(n_in, n_out), _activation(activation)]
        self.fc = nn.Sequential(nn.Flatten(), *fc, nn.Linear(10, 2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv(self.norm(x)))


def vgg19_features() -> nn.Sequential:
    """The 16-conv VGG-19 stack (torchvision layout, so ImageNet ``features.*`` keys load)."""
    from torchvision.models.vgg import cfgs, make_layers
    features = make_layers(cfgs["E"], batch_norm=False)
    for m in features.modules():
        if isinstance(m, nn.Conv2d):  # torchvision's VGG initialisation
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            nn.init.zeros_(m.bias)
    return features


class TransferHead(nn.Module):
    """The new fully connected head trained on a frozen backbone's features.

    Its output layer starts at zero, so the untrained head predicts the centre of the label
    range: the backbones' features are large, and a randomly initialised output would spend the
    first epochs undoing its own scale (it reached a worse validation loss in more epochs).
    """

    def __init__(self, in_features: int, hidden=(256, 64), dropout: float = 0.5, activation: str = "relu"):
        super().__init__()
        layers, n = [nn.Flatten()], in_features
        for h in hidden:
            layers += [nn.Dropout(dropout), nn.Linear(n, h), _activation(activation)]
            n = h
        out = nn.Linear(n, 2)
        nn.init.zeros_(out.weight)
        nn.init.zeros_(out.bias)
        self.net = nn.Sequential(*layers, out)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return self.net(f)


def backbone(name: str) -> nn.Module:
    """A pretrained-architecture conv stack, without weights (:mod:`e2e_course.learn.weights` loads them)."""
    if name == "vgg19":
        return vgg19_features()
    if name == "efficientnet_lite0":
        return EfficientNetLite0Features()
    raise ModelError(f"unknown backbone {name!r}; expected one of {', '.join(TRANSFER_KINDS)}")


class TransferModel(nn.Module):
    """A frozen conv backbone plus a new head with 2 outputs (paper section III; notebook 03).

    The backbone's classifier is dropped: at 66x200 VGG-19 gives 512x2x6 features and
    EfficientNet-Lite0 320x3x7, which the head reads directly. The backbone stays frozen and in
    inference mode (BatchNorm keeps its ImageNet statistics) even when the model trains.
    """

    def __init__(self, backbone_name: str, hidden=(256, 64), dropout: float = 0.5, activation: str = "relu",
                 input_shape=INPUT_SHAPE):
        super().__init__()
        self.config = {"hidden": [int(h) for h in hidden], "dropout": float(dropout),
                       "activation": activation, "input_shape": list(input_shape)}
        self.kind = backbone_name
        self.features = backbone(backbone_name)
        self.freeze_features()
        self.feature_shape = feature_shape(self.features, input_shape)
        c, h, w = self.feature_shape
        self.head = TransferHead(c * h * w, hidden, dropout, activation)

    def freeze_features(self) -> None:
        for p in self.features.parameters():
            p.requires_grad_(False)

    def train(self, mode: bool = True):
        super().train(mode)
        self.features.eval()  # frozen: always in inference mode
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x))


class VGG19Transfer(TransferModel):
    """VGG-19's 16 conv layers, frozen, and a new head: the paper's transfer model. Its input is
    RGB with ImageNet mean/std (``colour="rgb_imagenet"``), what its filters were trained on."""

    def __init__(self, **kw):
        super().__init__("vgg19", **kw)


class EfficientNetTransfer(TransferModel):
    """EfficientNet-Lite0's conv stack (ImageNet weights from a pip package, so it works offline),
    frozen, and the same head: the course's second transfer model. Input: RGB, (x - 127) / 128."""

    def __init__(self, **kw):
        super().__init__("efficientnet_lite0", **kw)


@torch.no_grad()
def feature_shape(features: nn.Module, input_shape=INPUT_SHAPE) -> tuple[int, int, int]:
    """Shape of a backbone's output for one input of ``input_shape`` (one forward pass of zeros)."""
    h, w = input_shape[1], input_shape[2]
    if h < 32 or w < 32:
        raise ModelError(f"input {tuple(input_shape)} is too small for a backbone with 5 stride-2 stages")
    device = next(features.parameters()).device
    out = features.eval()(torch.zeros(1, *input_shape, device=device))
    return tuple(int(v) for v in out.shape[1:])


def build_model(kind: str, **cfg) -> nn.Module:
    """``build_model("pilotnet", activation="relu")`` or ``build_model("efficientnet_lite0", hidden=(256, 64))``."""
    classes = {"pilotnet": PilotNet, "vgg19": VGG19Transfer, "efficientnet_lite0": EfficientNetTransfer}
    if kind not in classes:
        raise ModelError(f"unknown model kind {kind!r}; expected one of {', '.join(MODEL_KINDS)}")
    if "input_shape" in cfg:
        cfg["input_shape"] = tuple(cfg["input_shape"])
    try:
        return classes[kind](**cfg)
    except TypeError as exc:
        raise ModelError(f"bad settings for {kind}: {exc}") from None


def model_kind(model: nn.Module) -> str:
    if isinstance(model, PilotNet):
        return "pilotnet"
    if isinstance(model, TransferModel):
        return model.kind
    raise ModelError(f"{type(model).__name__} is not a course model")


def is_transfer(kind_or_model) -> bool:
    """True for a model (or kind) with a frozen pretrained backbone and a trained head."""
    kind = kind_or_model if isinstance(kind_or_model, str) else model_kind(kind_or_model)
    return kind in TRANSFER_KINDS


def count_parameters(model: nn.Module) -> tuple[int, int]:
    """(trainable, frozen) parameter counts."""
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    frozen = sum(p.numel() for p in model.parameters() if not p.requires_grad)
    return trainable, frozen


def describe(model: nn.Module) -> str:
    """One line: kind and parameter counts."""
    t, f = count_parameters(model)
    return f"{model_kind(model)}: {t:,} trainable + {f:,} frozen = {t + f:,} parameters"
