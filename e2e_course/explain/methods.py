"""Why the model steers (notebook 06): saliency maps, their sanity checks, saliency by class.

Every map answers "which pixels of the pre-processed input drive the prediction". Maps are
numpy float32 arrays (N, H, W) at the model input size (66x200 for the course models), in
[0, 1]: each map is divided by its maximum, and a map with no evidence stays all zeros.

* VisualBackProp (Bojarski et al., arXiv 1611.05418 and 1704.07911), written out here step by
  step (:func:`visual_backprop` also returns the intermediate maps);
* Grad-CAM (Selvaraju et al. 2017) on the deepest conv activation at least :data:`MIN_MAP_ROWS`
  rows tall (PilotNet's last one is a single row of 18), via captum's LayerGradCam;
* occlusion sensitivity (Zeiler & Fergus 2014), model-agnostic, via captum's Occlusion.

Grad-CAM and occlusion use captum (BSD-3, Meta), PyTorch's own attribution library, which
needs nothing beyond torch and numpy; it is imported on first use (importing it takes about a
second and loads matplotlib). The ``grad-cam`` package is not used: it depends on
``opencv-python``, which clashes with the ``opencv-python-headless`` this course installs.

Any model whose conv stack can be found works: ``.features`` (VGG-19 transfer, and any
backbone exposed the same way), else ``.conv`` (PilotNet, after its ``.norm``), else the
model's own Conv2d layers; ``layers=`` names the layers of any other model.

Also here: sanity checks after Adebayo et al. 2018, "Sanity checks for saliency maps"
(:func:`randomization_check`, :func:`input_sensitivity`), the share of saliency per scene
class (:func:`saliency_by_class`, :func:`crop_class_map`) and :func:`overlay` for display.
"""
from __future__ import annotations

import copy
from contextlib import contextmanager
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.modules.utils import _pair

from ..errors import CourseError

METHODS = ("vbp", "gradcam", "occlusion")
SIGNS = ("abs", "positive", "negative")
OUTPUTS = ("steering", "throttle")
# 12x20 windows every 6 rows / 10 columns tile a 66x200 input exactly: 10 x 19 = 190 occluded
# copies. A window is about one car or one dash of lane marking at that size.
OCCLUSION_WINDOW = (12, 20)
OCCLUSION_STRIDE = (6, 10)
OCCLUSION_BATCH = 64             # occluded inputs per forward pass
# A map whose pixel ranking keeps a Spearman correlation of 0.5 or more with the map of the same
# model re-initialised shows more of the input than of what the model learned.
RANDOMIZATION_THRESHOLD = 0.5
# The scene lies in horizontal bands (sky, far road, near road, bonnet edge): a map with fewer rows
# than this cannot tell them apart, so its share of saliency per class is not meaningful.
MIN_MAP_ROWS = 5

_DECONV_TYPES = (nn.Conv2d, nn.MaxPool2d, nn.AvgPool2d)


class ExplainError(CourseError, ValueError):
    """A bad saliency request: unknown method, a model without conv layers, a bad input."""


# ---------------------------------------------------------------- models, layers and inputs

def _is_leaf(module: nn.Module) -> bool:
    return next(module.children(), None) is None


def _is_activation_or_norm(module: nn.Module) -> bool:
    return type(module).__module__ == "torch.nn.modules.activation" or \
        isinstance(module, nn.modules.batchnorm._BatchNorm)


def _has_conv(module: nn.Module) -> bool:
    return any(isinstance(m, nn.Conv2d) for m in module.modules())


def conv_stack(model: nn.Module) -> nn.Module:
    """The module holding the conv layers: ``.features``, else ``.conv``, else the model (notebook 06)."""
    for name in ("features", "conv"):
        part = getattr(model, name, None)
        if isinstance(part, nn.Module) and _has_conv(part):
            return part
    if _has_conv(model):
        return model
    raise ExplainError(
        f"{type(model).__name__} has no Conv2d layers: VisualBackProp and Grad-CAM need a conv stack "
        "(a .features or .conv module); pass layers=[...] to name the layers of another model, "
        "or use method='occlusion', which needs none")


def _conv_output_index(modules: list, i: int) -> int:
    """Index of the output of conv ``modules[i]``: the last of the activations/norms right after it.

    Where the activation is a function in ``forward`` (``F.relu6(bn(conv(x)))``), that is the
    norm; the positive part that :func:`visual_backprop` averages then stands in for the ReLU.
    """
    while i + 1 < len(modules) and _is_activation_or_norm(modules[i + 1]):
        i += 1
    return i


def _resolve_layers(model: nn.Module, layers) -> list[nn.Module]:
    if isinstance(layers, (str, nn.Module)):
        layers = [layers]
    resolved = []
    for layer in layers:
        if isinstance(layer, str):
            try:
                layer = model.get_submodule(layer)
            except AttributeError:
                raise ExplainError(f"layer {layer!r} is not a submodule of {type(model).__name__}") from None
        elif not isinstance(layer, nn.Module) or all(layer is not m for m in model.modules()):
            raise ExplainError(f"layers must be submodules of the model (or their names), got {layer!r}")
        resolved.append(layer)
    if not resolved:
        raise ExplainError("layers= is empty: name at least one layer")
    return resolved


def _layer_names(model: nn.Module, layers) -> list[str] | None:
    """``layers`` as dotted names, so they also name the layers of a copy of ``model``."""
    if layers is None:
        return None
    names = {id(m): name for name, m in model.named_modules()}
    return [names[id(m)] for m in _resolve_layers(model, layers)]


def _check_input_shape(model: nn.Module, shape: tuple) -> None:
    config = getattr(model, "config", None)
    expected = config.get("input_shape") if isinstance(config, dict) else None
    if expected is not None and tuple(shape) != tuple(int(s) for s in expected):
        raise ExplainError(f"input has shape {tuple(shape)} per sample; {type(model).__name__} "
                           f"expects {tuple(expected)} (the pre-processed frame)")
    first_conv = next((m for m in model.modules() if isinstance(m, nn.Conv2d)), None)
    if first_conv is not None and first_conv.in_channels != shape[0]:
        raise ExplainError(f"input has {shape[0]} channels; the first conv of {type(model).__name__} "
                           f"takes {first_conv.in_channels}")


def _prepare_input(model: nn.Module, x) -> torch.Tensor:
    """``x`` checked and moved to the model's device and dtype, detached."""
    if isinstance(x, np.ndarray):
        x = torch.from_numpy(x)
    if not isinstance(x, torch.Tensor):
        raise ExplainError(f"x must be a torch tensor (N, C, H, W), got {type(x).__name__}")
    if x.dim() != 4 or len(x) == 0:
        raise ExplainError(f"x must be a non-empty batch of pre-processed inputs (N, C, H, W), got shape "
                           f"{tuple(x.shape)}; for one frame pass x[None]")
    if not x.is_floating_point():
        raise ExplainError(f"x must be the float pre-processed input (see e2e_course.data.preprocess), "
                           f"got dtype {x.dtype}")
    _check_input_shape(model, tuple(x.shape[1:]))
    param = next(model.parameters(), None)
    if param is None:
        return x.detach().float()
    return x.detach().to(device=param.device, dtype=param.dtype)


def _check_output_and_sign(output, sign: str) -> None:
    if isinstance(output, bool) or output not in range(len(OUTPUTS)):
        raise ExplainError(f"output must be 0 (steering) or 1 (throttle), got {output!r}")
    if sign not in SIGNS:
        raise ExplainError(f"sign {sign!r} unknown; expected one of {', '.join(SIGNS)}")


@contextmanager
def _inference_mode(model: nn.Module):
    """Eval mode (BatchNorm running statistics, no dropout), each module's own flag restored after."""
    flags = [(m, m.training) for m in model.modules()]
    model.eval()
    try:
        yield
    finally:
        for m, training in flags:
            m.training = training


def _normalise(maps: torch.Tensor) -> torch.Tensor:
    """(N, h, w) maps >= 0 divided by each one's maximum; an all-zero map stays zeros."""
    big = torch.finfo(maps.dtype).max
    maps = torch.nan_to_num(maps, nan=0.0, posinf=big, neginf=0.0).clamp(min=0)
    peak = maps.flatten(1).amax(1).clamp(min=torch.finfo(maps.dtype).tiny)
    return maps / peak[:, None, None]


def _to_numpy(maps: torch.Tensor) -> np.ndarray:
    return maps.detach().float().cpu().numpy()


# ---------------------------------------------------------------- VisualBackProp

@dataclass
class _Event:
    """One module's run during the recorded forward pass."""
    module: nn.Module
    in_hw: tuple | None
    out_hw: tuple
    mean_map: torch.Tensor       # (N, h, w): the output's positive part averaged over channels
    spatial: bool                # a leaf that may move or resize the map (conv, pool, resize)


@dataclass(frozen=True)
class VBPResult:
    """VisualBackProp's answer and its steps (notebook 06 shows each).

    ``saliency``: (N, H, W) at the input size, in [0, 1]. ``maps[i]``: (N, h_i, w_i) output of
    ``layers[i]`` averaged over channels, shallow to deep. ``masks[i]``: the running product at
    level i (deepest average scaled up and multiplied down to level i), each in [0, 1].
    """
    saliency: np.ndarray
    maps: list
    masks: list
    layers: list


def _record(model: nn.Module, x: torch.Tensor, modules: list) -> list[_Event]:
    """Runs ``model`` once, recording in execution order each of ``modules`` that outputs a map."""
    events = []

    def hook(module, inputs, output):
        if not (isinstance(output, torch.Tensor) and output.dim() == 4):
            return
        first = inputs[0] if inputs and isinstance(inputs[0], torch.Tensor) and inputs[0].dim() == 4 else None
        in_hw, out_hw = (None if first is None else tuple(first.shape[-2:])), tuple(output.shape[-2:])
        spatial = _is_leaf(module) and in_hw is not None and \
            (isinstance(module, _DECONV_TYPES) or in_hw != out_hw)
        # averaged now: an in-place activation further on would overwrite this output
        events.append(_Event(module, in_hw, out_hw, output.clamp(min=0).mean(1), spatial))

    unique = list({id(m): m for m in modules}.values())
    handles = [m.register_forward_hook(hook) for m in unique]
    try:
        with torch.no_grad():
            model(x)
    finally:
        for h in handles:
            h.remove()
    return events


def _at_least(hw: tuple, other: tuple) -> bool:
    return hw[0] >= other[0] and hw[1] >= other[1]


def _auto_points(events: list[_Event]) -> list[int]:
    """Indices of each conv's activation output on the main path (side branches such as
    squeeze-excitation, whose 1x1 maps are smaller than a deeper map, are left out)."""
    modules = [e.module for e in events]
    points = sorted({_conv_output_index(modules, i) for i, m in enumerate(modules) if isinstance(m, nn.Conv2d)})
    kept = []
    for i in reversed(points):
        if not kept or _at_least(events[i].out_hw, events[kept[-1]].out_hw):
            kept.append(i)
    return kept[::-1]


def _trace(model: nn.Module, x: torch.Tensor, layers) -> tuple[list[_Event], list[int]]:
    """Recorded events of one forward pass, and the indices of the VisualBackProp layers among them."""
    if layers is None:
        events = _record(model, x, [m for m in conv_stack(model).modules() if _is_leaf(m)])
        points = _auto_points(events)
    else:
        chosen = _resolve_layers(model, layers)
        events = _record(model, x, [m for m in model.modules() if _is_leaf(m)] + chosen)
        ids = {id(m) for m in chosen}
        points = [i for i, e in enumerate(events) if id(e.module) in ids]
        for shallow, deep in zip(points, points[1:]):
            if not _at_least(events[shallow].out_hw, events[deep].out_hw):
                raise ExplainError("the maps of layers= must never grow from one layer to the next (in the "
                                   f"order they run): {events[shallow].out_hw} comes before {events[deep].out_hw}")
    if not points:
        raise ExplainError(f"no conv layer of {type(model).__name__} (or of layers=) output a (N, C, h, w) "
                           "map in the forward pass")
    return events, points


def _deconv_geometry(module: nn.Module) -> tuple:
    """(kernel, stride, padding, dilation) pairs of a conv or pooling layer."""
    kernel = _pair(module.kernel_size)
    stride = _pair(module.stride if module.stride is not None else module.kernel_size)
    dilation = _pair(getattr(module, "dilation", 1))
    padding = module.padding
    if isinstance(padding, str):         # Conv2d(padding="same" | "valid")
        padding = tuple(d * (k - 1) // 2 for k, d in zip(kernel, dilation)) if padding == "same" else 0
    return kernel, stride, _pair(padding), dilation


def _fit(maps: torch.Tensor, hw: tuple) -> torch.Tensor:
    """(N, h, w) maps to exactly ``hw``: zero rows/cols added at the bottom/right, or cropped
    with the odd one at the bottom/right (the padding a TensorFlow "same" conv adds in its
    forward, or a ceil_mode pool's last window)."""
    (dh, dw) = (hw[0] - maps.shape[-2], hw[1] - maps.shape[-1])
    top, left = (-dh) // 2 if dh < 0 else 0, (-dw) // 2 if dw < 0 else 0
    return F.pad(maps, (-left, dw + left, -top, dh + top))


def deconvolve(mask: torch.Tensor, module: nn.Module, in_hw: tuple) -> torch.Tensor:
    """Scales an (N, h, w) mask up to ``in_hw``, the input size of ``module`` (notebook 06).

    A conv or pooling layer: ``conv_transpose2d`` with weights 1 and bias 0 and the layer's
    kernel size, stride, padding and dilation, so each output pixel collects the mask of every
    position whose window covers it. Any other layer that resizes: bilinear interpolation.
    """
    if not isinstance(module, _DECONV_TYPES):
        return F.interpolate(mask[:, None], size=in_hw, mode="bilinear", align_corners=False)[:, 0]
    kernel, stride, padding, dilation = _deconv_geometry(module)
    natural = [(n - 1) * s - 2 * p + d * (k - 1) + 1
               for n, k, s, p, d in zip(mask.shape[-2:], kernel, stride, padding, dilation)]
    # the forward's floor division dropped up to stride-1 rows/cols; output_padding gives them
    # back (torch allows it only below the stride or dilation); any rest is cropped or padded
    extra = [target - n for target, n in zip(in_hw, natural)]
    output_padding = tuple(e if 0 <= e < max(s, d) else 0 for e, s, d in zip(extra, stride, dilation))
    ones = mask.new_ones(1, 1, *kernel)
    up = F.conv_transpose2d(mask[:, None], ones, stride=stride, padding=padding,
                            output_padding=output_padding, dilation=dilation)[:, 0]
    return _fit(up, in_hw)


def _scale_up(mask: torch.Tensor, events: list[_Event], start: int, stop: int, target_hw: tuple) -> torch.Tensor:
    """Takes the mask at ``events[stop]`` back through the layers between it and ``events[start]``
    (``start=-1``: the input) to ``target_hw``, deepest layer first."""
    path, hw = [], target_hw
    for e in events[start + 1: stop + 1]:
        # main path only: a layer fed the current size whose output is not smaller than the goal
        if e.spatial and e.in_hw == hw and _at_least(e.out_hw, events[stop].out_hw):
            path.append(e)
            hw = e.out_hw
    for e in reversed(path):
        mask = deconvolve(mask, e.module, e.in_hw)
    if tuple(mask.shape[-2:]) != tuple(target_hw):      # no layer path found: resize
        mask = F.interpolate(mask[:, None], size=target_hw, mode="bilinear", align_corners=False)[:, 0]
    return mask


def visual_backprop(model: nn.Module, x, layers=None) -> VBPResult:
    """VisualBackProp (Bojarski et al. 2016/2017) with every step kept (notebook 06: why it steers).

    1. record the output of each conv layer's activation (forward hooks), in one forward pass;
    2. average each over channels (positive part: the same as the paper's for ReLU; for ELU it
       drops the small negative tail of inactive units);
    3. from the deepest average: scale it up to the next shallower layer's size by a
       deconvolution with weights 1 (:func:`deconvolve`), multiply point by point with that
       layer's average, and repeat down to the input size;
    4. normalise to [0, 1].

    The map depends only on the conv stack, so it is the same for steering and throttle.
    ``layers``: modules or dotted names to use instead of the conv stack's activations.
    """
    x = _prepare_input(model, x)
    with _inference_mode(model):
        events, points = _trace(model, x, layers)
    maps = [events[i].mean_map for i in points]
    mask = _normalise(maps[-1])
    masks = [mask]
    for deep in range(len(points) - 1, 0, -1):
        shallow = deep - 1
        mask = _scale_up(mask, events, points[shallow], points[deep], events[points[shallow]].out_hw)
        # rescaled at each level only to keep float32 in range: the final map is unchanged
        mask = _normalise(mask * maps[shallow])
        masks.insert(0, mask)
    saliency_map = _normalise(_scale_up(mask, events, -1, points[0], tuple(x.shape[-2:])))
    names = {id(m): name for name, m in model.named_modules()}
    return VBPResult(_to_numpy(saliency_map), [_to_numpy(m) for m in maps], [_to_numpy(m) for m in masks],
                     [names.get(id(events[i].module), type(events[i].module).__name__) for i in points])


# ---------------------------------------------------------------- Grad-CAM and occlusion (captum)

def gradcam_layer(model: nn.Module, x, layers=None, min_rows: int = MIN_MAP_ROWS) -> nn.Module:
    """The layer Grad-CAM reads: the last of ``layers``, else the deepest layer that
    :func:`visual_backprop` uses whose map is at least ``min_rows`` rows tall (else the tallest),
    found by running ``x[:1]`` once (notebook 06)."""
    if layers is not None:
        return _resolve_layers(model, layers)[-1]
    x = _prepare_input(model, x)[:1]
    with _inference_mode(model):
        events, points = _trace(model, x, layers=None)
    tall = [i for i in points if events[i].out_hw[0] >= min_rows]
    return events[tall[-1] if tall else points[0]].module


def map_grid(model: nn.Module, x, method: str, layers=None, window=OCCLUSION_WINDOW,
             stride=OCCLUSION_STRIDE) -> tuple[int, int]:
    """(rows, columns) of what a map of ``method`` can resolve on input ``x`` (notebook 06): Grad-CAM
    its layer's map (scaled up afterwards), occlusion its window positions, VisualBackProp its
    shallowest layer's map. Fewer than :data:`MIN_MAP_ROWS` rows: too coarse to read by class."""
    x = _prepare_input(model, x)[:1]
    h, w = x.shape[-2:]
    if method == "occlusion":
        wh, ww = min(int(window[0]), h), min(int(window[1]), w)
        return (h - wh) // int(stride[0]) + 1, (w - ww) // int(stride[1]) + 1
    if method == "gradcam":
        return _layer_output_hw(model, x, gradcam_layer(model, x, layers))
    if method != "vbp":
        raise ExplainError(f"unknown saliency method {method!r}; expected one of {', '.join(METHODS)}")
    with _inference_mode(model):
        events, points = _trace(model, x, layers)
    return tuple(events[points[0]].out_hw)


def _layer_output_hw(model: nn.Module, x: torch.Tensor, layer: nn.Module) -> tuple[int, int]:
    seen = []
    handle = layer.register_forward_hook(lambda module, inputs, output: seen.append(tuple(output.shape[-2:])))
    try:
        with _inference_mode(model), torch.no_grad():
            model(x)
    finally:
        handle.remove()
    return seen[-1]


def _explained_output(model: nn.Module, output: int, sign: str):
    """The scalar per sample that Grad-CAM and occlusion explain: |y|, y or -y of one output."""
    transform = {"abs": torch.abs, "positive": lambda y: y, "negative": torch.neg}[sign]

    def forward(x):
        return transform(model(x)[:, output])
    return forward


def grad_cam(model: nn.Module, x, output: int = 0, sign: str = "abs", layers=None) -> np.ndarray:
    """Grad-CAM of one output on a conv activation (:func:`gradcam_layer`: the deepest one at least
    :data:`MIN_MAP_ROWS` rows tall), bilinear to the input size (notebook 06).

    The outputs are regressions, so ``sign`` says what is explained: ``"abs"`` (default) the
    output's magnitude, i.e. "steer more to the side it steers" (for steering near 0 that side
    flips with noise: ask ``"positive"`` or ``"negative"`` then); ``"positive"`` the output itself
    (steer right, more throttle); ``"negative"`` its negative (steer left, less throttle).
    Grad-CAM's ReLU then keeps the evidence *for* that quantity. ``layers``: the last one is read.
    """
    from captum.attr import LayerAttribution, LayerGradCam
    _check_output_and_sign(output, sign)
    x = _prepare_input(model, x)
    cam = LayerGradCam(_explained_output(model, output, sign), gradcam_layer(model, x, layers))
    with _inference_mode(model), torch.enable_grad():
        attribution = cam.attribute(x, relu_attributions=True)
    up = LayerAttribution.interpolate(attribution, tuple(x.shape[-2:]), interpolate_mode="bilinear")
    return _to_numpy(_normalise(up[:, 0]))


def occlusion(model: nn.Module, x, output: int = 0, sign: str = "abs",
              window=OCCLUSION_WINDOW, stride=OCCLUSION_STRIDE) -> np.ndarray:
    """Occlusion sensitivity of one output, any model (notebook 06: the reference map).

    Slides a ``window`` (rows, cols) every ``stride`` over the input, sets it to 0 in the
    normalised input space (the mean grey of the pre-processing) and records how much the
    explained quantity (``sign``, as in :func:`grad_cam`) drops; each pixel gets the mean drop of
    the windows covering it, and rises are clipped to 0.
    """
    from captum.attr import Occlusion
    _check_output_and_sign(output, sign)
    x = _prepare_input(model, x)
    h, w = x.shape[-2:]
    window = (min(int(window[0]), h), min(int(window[1]), w))
    stride = (int(stride[0]), int(stride[1]))
    if min(window + stride) < 1 or stride[0] > window[0] or stride[1] > window[1]:
        raise ExplainError(f"occlusion needs 1 <= stride <= window, got window {window}, stride {stride}")
    c = x.shape[1]
    with _inference_mode(model), torch.no_grad():
        attribution = Occlusion(_explained_output(model, output, sign)).attribute(
            x, sliding_window_shapes=(c, *window), strides=(c, *stride), baselines=0.0,
            perturbations_per_eval=max(1, OCCLUSION_BATCH // len(x)))
    return _to_numpy(_normalise(attribution.mean(1)))


def saliency(model: nn.Module, x, method: str = "vbp", output: int = 0, *, sign: str = "abs",
             layers=None, window=OCCLUSION_WINDOW, stride=OCCLUSION_STRIDE) -> np.ndarray:
    """(N, H, W) saliency maps in [0, 1] for a batch ``x`` (N, C, H, W) (notebook 06: why it steers).

    ``method``: ``"vbp"`` (:func:`visual_backprop`; ``output``/``sign`` do not apply),
    ``"gradcam"`` (:func:`grad_cam`) or ``"occlusion"`` (:func:`occlusion`; ``window``/``stride``).
    ``output``: 0 steering, 1 throttle. ``layers``: conv layers of a model the search misses.
    """
    if method not in METHODS:
        raise ExplainError(f"unknown saliency method {method!r}; expected one of {', '.join(METHODS)}")
    _check_output_and_sign(output, sign)
    if method == "vbp":
        return visual_backprop(model, x, layers=layers).saliency
    if method == "gradcam":
        return grad_cam(model, x, output, sign, layers=layers)
    return occlusion(model, x, output, sign, window=window, stride=stride)


# ---------------------------------------------------------------- sanity checks (Adebayo et al. 2018)

def randomized_copy(model: nn.Module, seed: int = 0) -> nn.Module:
    """A deep copy of ``model`` with every layer re-initialised (frozen ones too); global RNG untouched."""
    clone = copy.deepcopy(model)
    cuda = sorted({p.device.index or 0 for p in clone.parameters() if p.is_cuda})
    with torch.random.fork_rng(devices=cuda):
        torch.manual_seed(seed)
        for m in clone.modules():
            if callable(getattr(m, "reset_parameters", None)):
                m.reset_parameters()
    return clone


def _ranks(values: np.ndarray) -> np.ndarray:
    """0-based ranks, ties sharing their mean rank (saliency maps have many equal zeros)."""
    _, inverse, counts = np.unique(values, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts)
    return ((ends - counts + ends - 1) / 2)[inverse.ravel()]


def rank_correlation(maps_a, maps_b) -> float:
    """Mean over the batch of the Spearman rank correlation of two maps' pixels (a constant map: 0).

    Spearman = the Pearson correlation of the ranks, ties averaged (as ``scipy.stats.spearmanr``).
    """
    a, b = np.asarray(maps_a, np.float64), np.asarray(maps_b, np.float64)
    if a.shape != b.shape:
        raise ExplainError(f"maps differ in shape: {a.shape} vs {b.shape}")
    values = []
    for p, q in zip(a.reshape(-1, a.shape[-2] * a.shape[-1]), b.reshape(-1, b.shape[-2] * b.shape[-1])):
        rp, rq = _ranks(p) - (p.size - 1) / 2, _ranks(q) - (q.size - 1) / 2   # mean rank is (n-1)/2
        scale = np.sqrt((rp ** 2).sum() * (rq ** 2).sum())
        values.append(float((rp * rq).sum() / scale) if scale > 0 else 0.0)
    return float(np.mean(values))


@dataclass(frozen=True)
class RandomizationCheck:
    """The model-randomisation test: a faithful map must change when the weights are random.

    ``frames``: maps compared; ``empty``: frames where the trained model's map was all zero,
    left out of the correlation (an empty map ranks nothing, so it would count as a change).
    With every map empty the check cannot tell: ``correlation`` is NaN and it does not pass.
    """
    method: str
    correlation: float
    threshold: float
    frames: int = 0
    empty: int = 0

    @property
    def decided(self) -> bool:
        return bool(np.isfinite(self.correlation))

    @property
    def passed(self) -> bool:
        return self.decided and self.correlation < self.threshold

    @property
    def verdict(self) -> str:
        if not self.decided:
            return f"{self.method} cannot tell: the trained model's map is empty on all {self.frames} frames"
        what = "passes" if self.passed else "fails"
        why = "the map depends on what the model learned" if self.passed else \
            "a model that learned nothing gives much the same map: it shows the input, not the model"
        relation = "<" if self.passed else ">="
        left_out = f" ({self.empty} of {self.frames} empty maps left out)" if self.empty else ""
        return f"{self.method} {what}: rank correlation {self.correlation:.2f} {relation} {self.threshold} " \
               f"with a re-initialised copy{left_out}; {why}"


def randomization_check(model: nn.Module, x, method: str = "vbp", output: int = 0, *, seed: int = 0,
                        threshold: float = RANDOMIZATION_THRESHOLD, **options) -> RandomizationCheck:
    """Rank correlation between the maps of ``model`` and of a re-initialised copy (notebook 06).

    Every layer is re-initialised at once (Adebayo et al.'s full randomisation, not their
    layer-by-layer cascade). Passes below ``threshold`` (:data:`RANDOMIZATION_THRESHOLD`).
    Frames where the trained model's map is empty are left out (see :class:`RandomizationCheck`).
    ``options``: passed to :func:`saliency` (``sign``, ``layers``, ``window``, ``stride``).
    """
    options["layers"] = _layer_names(model, options.get("layers"))
    trained = saliency(model, x, method, output, **options)
    randomised = saliency(randomized_copy(model, seed), x, method, output, **options)
    lit = trained.reshape(len(trained), -1).max(axis=1) > 0
    correlation = rank_correlation(trained[lit], randomised[lit]) if lit.any() else float("nan")
    return RandomizationCheck(method, correlation, float(threshold), len(trained), int((~lit).sum()))


@dataclass(frozen=True)
class InputSensitivity:
    """Mean absolute change of the map (in [0, 1]) and of the explained output for two input changes."""
    method: str
    map_change_relevant: float
    map_change_irrelevant: float
    output_change_relevant: float
    output_change_irrelevant: float

    @property
    def passed(self) -> bool:
        """The map moves more for the change that matters than for the one that does not."""
        return self.map_change_relevant > self.map_change_irrelevant


def _predict(model: nn.Module, x: torch.Tensor) -> torch.Tensor:
    with _inference_mode(model), torch.no_grad():
        return model(x)


def input_sensitivity(model: nn.Module, x, x_relevant, x_irrelevant, method: str = "vbp", output: int = 0,
                      **options) -> InputSensitivity:
    """How much the map changes for an input change that matters vs one that does not (notebook 06).

    ``x_relevant``: ``x`` changed where the output should depend on it (a lane marking moved);
    ``x_irrelevant``: changed where it should not (a cloud). Also reports the output changes,
    which show whether the model itself agrees which change matters. ``options``: passed to
    :func:`saliency`.
    """
    inputs = [_prepare_input(model, v) for v in (x, x_relevant, x_irrelevant)]
    if not inputs[0].shape == inputs[1].shape == inputs[2].shape:
        raise ExplainError("x, x_relevant and x_irrelevant must have the same shape")
    base, relevant, irrelevant = (saliency(model, v, method, output, **options) for v in inputs)
    y = [_predict(model, v)[:, output] for v in inputs]
    return InputSensitivity(method, float(np.abs(relevant - base).mean()), float(np.abs(irrelevant - base).mean()),
                            float((y[1] - y[0]).abs().mean()), float((y[2] - y[0]).abs().mean()))


# ---------------------------------------------------------------- saliency by scene class

@dataclass(frozen=True)
class ClassShare:
    """One scene class's share of the saliency and of the pixels (notebook 06)."""
    name: str
    code: int
    saliency: float
    pixels: float

    @property
    def enrichment(self) -> float:
        """Saliency share over pixel share: above 1, the model looks at this class more than its size."""
        return self.saliency / self.pixels if self.pixels else 0.0

    def __str__(self) -> str:
        return f"{self.name}: {self.saliency:.0%} of the saliency, {self.pixels:.0%} of the pixels"


def _class_codes(class_names) -> dict[int, str]:
    if isinstance(class_names, dict):
        return {int(k): str(v) for k, v in class_names.items()}
    return {i: str(name) for i, name in enumerate(class_names)}


def saliency_by_class(maps, class_maps, class_names) -> dict[str, ClassShare]:
    """For each class, its share of the total saliency and of the pixels (notebook 06).

    ``maps``: (N, H, W) or (H, W) saliency; ``class_maps``: integer class codes of the same shape
    (see :func:`crop_class_map`); ``class_names``: a list (code = index) or {code: name}. Each
    frame's map is first scaled to sum 1, so every frame counts the same; frames with an all-zero
    map carry no saliency (if all are zero, every saliency share is 0).
    """
    m = np.nan_to_num(np.asarray(maps, np.float64)).clip(min=0)
    classes = np.asarray(class_maps)
    if m.shape != classes.shape:
        raise ExplainError(f"maps {m.shape} and class maps {classes.shape} differ in shape "
                           "(crop_class_map brings a full-frame class map to the model input size)")
    if not np.issubdtype(classes.dtype, np.integer):
        raise ExplainError(f"class maps must hold integer class codes, got dtype {classes.dtype}")
    codes = _class_codes(class_names)
    unknown = sorted(set(np.unique(classes).tolist()) - set(codes))
    if unknown:
        raise ExplainError(f"class codes {unknown} have no name in class_names")
    m, classes = m.reshape(-1, *m.shape[-2:]), classes.reshape(-1, *classes.shape[-2:])
    totals = m.sum(axis=(1, 2))
    lit = totals > 0
    per_frame = m[lit] / totals[lit][:, None, None]
    n_lit = max(int(lit.sum()), 1)
    return {name: ClassShare(name, code, float(per_frame[classes[lit] == code].sum() / n_lit),
                             float((classes == code).mean()))
            for code, name in sorted(codes.items())}


def format_class_shares(shares: dict[str, ClassShare]) -> str:
    """A small table: class, saliency share, pixel share, enrichment, most salient first."""
    rows = [f"{'class':12} {'saliency':>9} {'pixels':>8} {'ratio':>6}"]
    for s in sorted(shares.values(), key=lambda s: -s.saliency):
        rows.append(f"{s.name:12} {s.saliency:9.1%} {s.pixels:8.1%} {s.enrichment:6.1f}")
    return "\n".join(rows)


def crop_class_map(class_map, top: int | None = None, bottom: int | None = None, left: int | None = None,
                   right: int | None = None, out_height: int = 66, out_width: int = 200) -> np.ndarray:
    """A full-frame class map (H, W) or (N, H, W) through the frame's crop and resize (notebook 06).

    Crops rows ``top:bottom`` and columns ``left:right`` (``None``: the frame edge, as in
    :class:`e2e_course.data.preprocess.PreprocessConfig`), then resizes by nearest neighbour at pixel
    centres (the frame's INTER_AREA resize is centre-aligned too), so codes are never blended.
    """
    classes = np.asarray(class_map)
    if classes.ndim not in (2, 3) or not np.issubdtype(classes.dtype, np.integer):
        raise ExplainError(f"class map must be an integer array (H, W) or (N, H, W), got {classes.dtype} "
                           f"{classes.shape}")
    h, w = classes.shape[-2:]
    top, bottom = 0 if top is None else top, h if bottom is None else bottom
    left, right = 0 if left is None else left, w if right is None else right
    if not (0 <= top < bottom <= h and 0 <= left < right <= w) or out_height < 1 or out_width < 1:
        raise ExplainError(f"crop rows {top}:{bottom}, columns {left}:{right} to {out_height}x{out_width} "
                           f"does not fit a {h}x{w} class map")
    cropped = classes[..., top:bottom, left:right]
    ch, cw = bottom - top, right - left
    rows = np.minimum(((np.arange(out_height) + 0.5) * ch / out_height).astype(int), ch - 1)
    cols = np.minimum(((np.arange(out_width) + 0.5) * cw / out_width).astype(int), cw - 1)
    return cropped[..., rows[:, None], cols[None, :]]


# ---------------------------------------------------------------- display

def overlay(frame_rgb: np.ndarray, saliency_map, alpha: float = 0.5, colormap: int = cv2.COLORMAP_JET) -> np.ndarray:
    """A uint8 RGB image: the map in a colour map blended over the frame (notebook 06).

    ``frame_rgb``: (H, W, 3) uint8, the region the model sees (the cropped frame or the model
    input shown with ``to_display``); the (h, w) map is resized to it bilinearly if sizes differ.
    ``alpha``: weight of the colour map (0: the frame alone, 1: the colour map alone).
    """
    frame = np.asarray(frame_rgb)
    if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
        raise ExplainError(f"frame must be uint8 RGB (H, W, 3), got {frame.dtype} {frame.shape}")
    if isinstance(saliency_map, torch.Tensor):
        saliency_map = saliency_map.detach().cpu().numpy()
    heat = np.clip(np.nan_to_num(np.asarray(saliency_map, np.float32)), 0.0, 1.0)
    if heat.ndim != 2:
        raise ExplainError(f"overlay takes one (H, W) map, got shape {heat.shape}; pass maps[i]")
    if not 0.0 <= alpha <= 1.0:
        raise ExplainError(f"alpha must lie in [0, 1], got {alpha}")
    if heat.shape != frame.shape[:2]:
        heat = cv2.resize(heat, (frame.shape[1], frame.shape[0]), interpolation=cv2.INTER_LINEAR)
    coloured = cv2.applyColorMap(np.round(heat * 255).astype(np.uint8), colormap)
    coloured = cv2.cvtColor(coloured, cv2.COLOR_BGR2RGB)
    return cv2.addWeighted(np.ascontiguousarray(frame), 1.0 - alpha, coloured, alpha, 0.0)
