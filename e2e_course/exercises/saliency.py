"""Checks for the exercises of notebook 06 (why it steers: saliency maps and their sanity checks).

Each ``check_*`` function takes the learner's answer, prints whether it is right (with a hint
when it is not) and returns True or False; none raises on a wrong or missing answer, so a
notebook runs from top to bottom before any exercise is done.
"""
from __future__ import annotations

import copy

import numpy as np

from .answers import correct, not_yet, number, pair

HEAD_SEED = 0          # exercise 3: torch.manual_seed(HEAD_SEED) right before re-initialising the head


def pilotnet_convs() -> list[tuple[int, int]]:
    """(kernel, stride) of each conv layer of the course's PilotNet, read from the model itself."""
    from torch import nn

    from ..learn.models import PilotNet
    return [(m.kernel_size[0], m.stride[0]) for m in PilotNet().conv if isinstance(m, nn.Conv2d)]


def pilotnet_map_sizes(height: int = 66, width: int = 200) -> list[tuple[int, int]]:
    """(rows, columns) of each PilotNet conv layer's output, shallow to deep (no padding)."""
    sizes, h, w = [], height, width
    for k, s in pilotnet_convs():
        h, w = (h - k) // s + 1, (w - k) // s + 1
        sizes.append((h, w))
    return sizes


def check_vbp_map_sizes(sizes) -> bool:
    """Exercise 1: the (rows, columns) of the five averaged maps VisualBackProp multiplies for
    PilotNet on a 66x200 input, shallow to deep (work them out from the layers, then compare
    with ``visual_backprop(model, x).maps``)."""
    want = pilotnet_map_sizes()
    try:
        got = [tuple(int(v) for v in s) for s in sizes]
    except (TypeError, ValueError):
        return not_yet("give five (rows, columns) pairs, e.g. [(31, 98), ...]; a conv with kernel k, "
                                  "stride s and no padding turns n into (n - k) // s + 1")
    if len(got) != len(want):
        return not_yet(f"PilotNet has {len(want)} conv layers, you gave {len(got)} sizes")
    for i, (g, w) in enumerate(zip(got, want)):
        if g == w:
            continue
        k, s = pilotnet_convs()[i]
        if g[0] == w[0]:
            return not_yet(f"layer {i + 1}: the rows are right, check the columns: (n - k) // s + 1")
        rows_in = want[i - 1][0] if i else 66
        return not_yet(f"layer {i + 1} ({k}x{k}, stride {s}) takes {rows_in} rows: (n - k) // s + 1 "
                                  f"is not {g[0]}")
    return correct(f"{want}: the deepest map is {want[-1][0]} row(s) of {want[-1][1]}, so Grad-CAM on it could only "
                   "say which columns matter (the course's Grad-CAM reads a taller layer); VisualBackProp brings "
                   "back the rows from the shallower maps")


def check_sky_share(share, class_map, config) -> bool:
    """Exercise 2: the fraction (0..1) of the *model input* that is sky, for one full-frame
    ``class_map`` (H, W) and the checkpoint's pre-processing ``config``: crop and resize the
    class map exactly as the frame (``crop_class_map``), then count."""
    from ..explain.methods import crop_class_map
    from ..sim.dashcam import SKY
    v = number(share)
    if v is None:
        return not_yet("give one number between 0 and 1")
    class_map = np.asarray(class_map)
    top, bottom, left, right = config.crop_box(class_map.shape)
    seen = crop_class_map(class_map, top, bottom, left, right, config.out_height, config.out_width)
    want, whole = float((seen == SKY).mean()), float((class_map == SKY).mean())
    if abs(v - want) < 0.005:
        return correct(f"{want:.1%} of what the model sees is sky (the whole frame: {whole:.1%}); the crop "
                             f"keeps rows {top}..{bottom} of {class_map.shape[0]}")
    if abs(v - whole) < 0.005:
        return not_yet(f"{whole:.1%} is the whole frame's sky; the model sees rows {top}..{bottom} only: "
                                  "crop the class map as the frame is cropped")
    if 1 < v <= 100:
        return not_yet("a fraction between 0 and 1, not a percentage")
    return not_yet("count the sky pixels (code dashcam.SKY) of the cropped class map and divide by its size")


def head_randomisation(model, x) -> tuple[float, float]:
    """Rank correlations (VisualBackProp, Grad-CAM) between ``model``'s maps on ``x`` and those of a
    copy whose fully connected head ``fc`` is re-initialised after ``torch.manual_seed(HEAD_SEED)``."""
    import torch

    from ..explain.methods import rank_correlation, saliency
    clone = copy.deepcopy(model)
    with torch.random.fork_rng():
        torch.manual_seed(HEAD_SEED)
        for m in clone.fc.modules():
            if callable(getattr(m, "reset_parameters", None)):
                m.reset_parameters()
    return tuple(rank_correlation(saliency(model, x, m), saliency(clone, x, m)) for m in ("vbp", "gradcam"))


def check_head_randomisation(vbp_correlation, gradcam_correlation, model, x) -> bool:
    """Exercise 3: re-initialise only PilotNet's fully connected head (``model.fc``, after
    ``torch.manual_seed(0)``), keep its conv layers, and give the rank correlation of the trained and
    the re-initialised model's maps on ``x``, for VisualBackProp and for Grad-CAM. The check
    recomputes both on ``model`` and ``x``."""
    v, g = number(vbp_correlation), number(gradcam_correlation)
    if v is None or g is None:
        return not_yet("give two correlations (numbers between -1 and 1): VisualBackProp's, Grad-CAM's")
    try:
        want_v, want_g = head_randomisation(model, x)
    except (AttributeError, TypeError, ValueError, RuntimeError) as exc:
        return not_yet(f"pass PilotNet's model and the inputs you used (pilot.model, x3): {exc}")
    if abs(v - want_v) > 0.02:
        return not_yet("not VisualBackProp's correlation on these frames: did you re-initialise the conv layers "
                       "too (randomized_copy does all of them), or compare other frames?")
    if abs(g - want_g) > 0.02:
        return not_yet("not Grad-CAM's correlation on these frames: re-initialise model.fc only, right after "
                       "torch.manual_seed(0) (in the order fc.modules() lists them), then compute both maps again")
    return correct(f"VisualBackProp {want_v:.2f}: it never reads the head, so it cannot tell a trained head from "
                   f"a random one; Grad-CAM {want_g:.2f}: its gradients come through the head")


def vehicle_gain(shares) -> float:
    """How much more a method's map favours vehicles on braking frames than on lane keeping:
    the vehicles' enrichment (saliency share / pixel share) on braking minus on lane keeping."""
    return shares["braking"]["vehicle"].enrichment - shares["lane_center"]["vehicle"].enrichment


def check_braking_vehicles(answer, shares_by_method: dict) -> bool:
    """Exercise 4: from notebook 06's table (``where_it_looks(...)[model]``, method -> Shares), the
    vehicles' enrichment on braking frames minus on lane-keeping frames, for Grad-CAM and for
    occlusion: ``answer = (gradcam_difference, occlusion_difference)``."""
    got = pair(answer)
    if got is None:
        return not_yet("give two numbers, (Grad-CAM's, occlusion's): the vehicles' enrichment on braking frames "
                       "minus on lane-keeping frames")
    try:
        want = {m: vehicle_gain(shares_by_method[m]) for m in ("gradcam", "occlusion")}
    except (KeyError, TypeError):
        return not_yet("pass the shares of one model: where_it_looks(...)['pilotnet'] with gradcam and "
                       "occlusion, on frames of lane keeping and braking")
    for value, (m, w) in zip(got, want.items()):
        if abs(value - w) > 0.01 + 0.01 * abs(w):
            return not_yet(f"the {m} number is off: enrichment is ClassShare.enrichment (saliency share over pixel "
                           "share) of 'vehicle', in the 'braking' group minus the 'lane_center' group")
    numbers = ", ".join(f"{m} {w:+.2f}" for m, w in want.items())
    if min(want.values()) > 0 or max(want.values()) < 0:
        says = "more" if min(want.values()) > 0 else "less"
        return correct(f"{numbers}: on braking frames both maps put {says} of themselves on vehicles, relative "
                       "to their size, than on lane keeping")
    return correct(f"{numbers}: the two methods disagree, so neither is evidence alone")
