"""Checks for the exercises of notebook 06 (why it steers: saliency maps and their sanity checks).

Each ``check_*`` function takes the learner's answer, prints whether it is right (with a hint
when it is not) and returns True or False; none raises on a wrong or missing answer, so a
notebook runs from top to bottom before any exercise is done.
"""
from __future__ import annotations

import numpy as np

from .answers import correct, not_yet, number

# PilotNet's conv layers for a 66x200 input: (kernel, stride) of each, no padding.
PILOTNET_CONVS = ((5, 2), (5, 2), (5, 2), (3, 1), (3, 1))


def pilotnet_map_sizes(height: int = 66, width: int = 200) -> list[tuple[int, int]]:
    """(rows, columns) of each PilotNet conv layer's output, shallow to deep."""
    sizes, h, w = [], height, width
    for k, s in PILOTNET_CONVS:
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
        k, s = PILOTNET_CONVS[i]
        if g[0] == w[0]:
            return not_yet(f"layer {i + 1}: the rows are right, check the columns: (n - k) // s + 1")
        rows_in = want[i - 1][0] if i else 66
        return not_yet(f"layer {i + 1} ({k}x{k}, stride {s}) takes {rows_in} rows: (n - k) // s + 1 "
                                  f"is not {g[0]}")
    return correct(f"{want}: the deepest map is one row of 18, so Grad-CAM on it can only say which "
                         "columns matter; VisualBackProp brings back the rows from the shallower maps")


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


def check_head_randomisation(vbp_correlation, gradcam_correlation) -> bool:
    """Exercise 3: re-initialise only PilotNet's fully connected head (``model.fc``), keep its conv
    layers, and give the rank correlation of the trained and the re-initialised model's maps,
    for VisualBackProp and for Grad-CAM (``rank_correlation`` on the same frames)."""
    v, g = number(vbp_correlation), number(gradcam_correlation)
    if v is None or g is None:
        return not_yet("give two correlations (numbers between -1 and 1): VisualBackProp's, Grad-CAM's")
    if v < 0.999:
        return not_yet(f"VisualBackProp at {v:.2f}? It averages the conv layers' activations only: did "
                                  "you re-initialise the conv layers too (randomized_copy does all of them)?")
    if g >= 0.999:
        return not_yet("Grad-CAM unchanged? Its weights are the gradients of the output, which flow "
                                  "through the head: re-initialise model.fc and compute both maps again")
    return correct(f"VisualBackProp {v:.2f}: it never reads the head, so it cannot tell a trained head from "
                         f"a random one; Grad-CAM {g:.2f}: its gradients come through the head")


def check_braking_vehicles(answer, shares_by_method: dict) -> bool:
    """Exercise 4: from notebook 06's table (``where_it_looks(...)[model]``, method -> Shares): do
    braking frames put more of the map on vehicles, relative to their pixels, than lane-keeping
    frames, for both Grad-CAM and occlusion? Answer True or False."""
    if not isinstance(answer, bool):
        return not_yet("answer True or False")
    try:
        more = {m: shares_by_method[m]["braking"]["vehicle"].enrichment >
                shares_by_method[m]["lane_center"]["vehicle"].enrichment for m in ("gradcam", "occlusion")}
    except (KeyError, TypeError):
        return not_yet("pass the shares of one model: where_it_looks(...)['pilotnet'] with gradcam and "
                                  "occlusion, on frames of lane keeping and braking")
    want = all(more.values())
    detail = ", ".join(f"{m}: {'more' if v else 'not more'}" for m, v in more.items())
    if answer == want:
        return correct(f"{detail} (enrichment = saliency share / pixel share of the vehicles)")
    return not_yet("compare the vehicle column's ratio (saliency / pixels) of braking and lane keeping "
                              "for each method; the answer is True only if both methods say more")
