"""``e2e-course explain``: where a trained model looks, on dataset frames or on frames the expert
drives (notebook 06). Writes one overlay PNG per frame, a summary figure and ``explain.json``."""
from __future__ import annotations

import time
from pathlib import Path

from .common import EXPLAIN_FRAMES, SEED, add_preset

DEFAULT_FRAMES = 8
AUTO = "auto"


def add_arguments(p) -> None:
    p.description += (" Writes DIR/overlay-NN.png (the map over each frame; the region the model does not see "
                      "is dimmed), DIR/summary.png (frames, maps, and with --seed the share of saliency on each "
                      "scene class) and DIR/explain.json (predictions, the randomisation sanity check, the shares).")
    p.add_argument("--checkpoint", required=True, metavar="CKPT")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--data", metavar="DIR", help="explain frames of this dataset (the checkpoint's view and "
                                                      "frame size; no class maps)")
    source.add_argument("--seed", type=SEED, help="let the scripted expert drive from this seed (45/20/35 mix) and "
                                                 "explain its frames; on the dashcam each comes with its class map")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the PNGs and explain.json")
    p.add_argument("--method", default=AUTO,
                   help="auto (default: Grad-CAM, or occlusion when Grad-CAM fails the randomisation check on "
                        "this model and these frames), gradcam (Grad-CAM at the deepest conv layer whose map "
                        "is tall enough to read by class), occlusion (model-agnostic, ~190 forward passes a frame) or vbp "
                        "(VisualBackProp: a forward pass, no gradient; fails the check on the course's models)")
    p.add_argument("--frames", type=EXPLAIN_FRAMES, default=DEFAULT_FRAMES,
                   help=f"frames to explain, spread over the expert's strategies (default {DEFAULT_FRAMES})")
    p.add_argument("--output", default="steering", help="the output Grad-CAM and occlusion explain: steering "
                                                        "(default) or throttle; VisualBackProp has one map for both")
    add_preset(p)


def run(args) -> int:
    from ..learn.checkpoint import load_checkpoint
    from ..explain.maps import check_output
    from ..explain.methods import METHODS, ExplainError
    if args.method != AUTO and args.method not in METHODS:
        raise ExplainError(f"--method {args.method!r} unknown; expected {AUTO} or one of {', '.join(METHODS)}")
    check_output(args.output)
    obj = load_checkpoint(args.checkpoint)
    dataset = open_matching_dataset(args.data, obj["meta"], args.checkpoint) if args.data else None
    return explain(args, obj, dataset)


def open_matching_dataset(folder, meta: dict, checkpoint):
    """The dataset at ``folder``, refused (naming both) unless its view and frame size are the checkpoint's."""
    from ..data.dataset import dataset_view, open_dataset
    from ..explain.methods import ExplainError
    ds = open_dataset(folder)
    view, shape = dataset_view(ds.manifest), tuple(ds.frame_shape)
    want_view, want_shape = meta.get("view"), tuple(meta.get("frame_shape") or shape)
    if (want_view is not None and view != want_view) or shape != want_shape:
        raise ExplainError(f"--data {folder}: {view!r} view, frames {shape}; the checkpoint {checkpoint} was trained "
                           f"on the {want_view!r} view, frames {want_shape}: explain it on frames like its own")
    return ds


def frames_for(args, meta: dict, dataset):
    """The frames to explain: picked from ``dataset``, or rendered while the expert drives."""
    from ..explain.methods import ExplainError
    from ..explain.maps import GROUPS, drive_expert, frames_from_dataset
    if dataset is not None:
        return frames_from_dataset(dataset, args.frames)
    if meta.get("backend", "highway") != "highway":
        raise ExplainError(f"--seed drives highway-env, but {args.checkpoint} was trained on {meta['backend']!r} "
                           "frames: use --data with a dataset of them")
    per_strategy = -(-args.frames // len(GROUPS))
    return drive_expert(args.seed, per_strategy=per_strategy, preset=args.preset,
                        view=meta.get("view") or "dashcam").pick(args.frames)


def explain(args, obj: dict, dataset) -> int:
    from ..learn.checkpoint import model_from_checkpoint
    from ..data.preprocess import PreprocessConfig
    from ..explain.maps import AUTO_ORDER, Explainer, class_shares, choose_method
    from ..explain.methods import randomization_check
    from ..files import atomic_write_json
    meta, t0 = obj["meta"], time.perf_counter()
    kind = meta["model_kind"]
    first = AUTO_ORDER[0] if args.method == AUTO else args.method
    ex = Explainer(model_from_checkpoint(obj, args.checkpoint), PreprocessConfig.from_dict(meta["preprocess"]),
                   first, args.output, kind, threads=1 if kind == "pilotnet" else None)
    frames = frames_for(args, meta, dataset)
    x = ex.inputs(frames.frames)
    if args.method == AUTO:
        choice = choose_method(ex, x)
        ex, check, tried = ex.with_method(choice.method), choice.check, choice.checks
    else:
        check = randomization_check(ex.model, x, ex.method, ex.output, layers=ex.layers_for(ex.method, x))
        tried = {ex.method: check}
    maps = ex.maps_of_inputs(x)
    grid = ex.map_grid(x)
    shares = class_shares(maps, ex.class_maps(frames.class_maps), frames.strategies, grid) \
        if frames.class_maps is not None else None
    summary = write_outputs(args, ex, frames, maps, shares, check)
    summary.update(method_choice=method_choice_line(args.method, ex, x, tried), map_grid=list(grid),
                   layer=ex.layer_name(x), checks_tried={m: c.verdict for m, c in tried.items()},
                   seconds=time.perf_counter() - t0)
    atomic_write_json(Path(args.out) / "explain.json", summary)
    print_summary(args.out, ex, frames, summary, shares)
    return 0


def method_choice_line(asked: str, ex, x, tried: dict) -> str:
    """Which method the maps use and why, in one sentence."""
    from ..explain.maps import METHOD_LABELS
    grid = "x".join(map(str, ex.map_grid(x)))
    layer = ex.layer_name(x)
    what = f"{METHOD_LABELS[ex.method]}" + (f" at {layer}" if layer else "") + f" ({grid} map)"
    if asked != AUTO:
        return f"{what}, as asked"
    if tried[ex.method].passed:
        skipped = [METHOD_LABELS[m] for m in tried if m != ex.method]
        return f"{what}, chosen by default: it passes the randomisation check on this model" + \
            (f" ({', '.join(skipped)} did not)" if skipped else "")
    return f"{what}: no method of the default order passes the randomisation check on this model; read none alone"


def write_outputs(args, ex, frames, maps, shares, check) -> dict:
    """The overlays and summary.png in ``args.out``; returns explain.json's content so far."""
    import cv2

    from ..explain.maps import METHOD_LABELS, SHARE_CLASSES, plot_maps
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    predicted = ex.predict(frames.frames)
    rows = []
    for i, (frame, m) in enumerate(zip(frames.frames, maps)):
        name = f"overlay-{i:02d}.png"
        img = cv2.resize(ex.overlay(frame, m), None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
        cv2.imwrite(str(out / name), img[..., ::-1])
        rows.append({"image": name, "strategy": str(frames.strategies[i]),
                     "label": [float(v) for v in frames.controls[i]], "predicted": [float(v) for v in predicted[i]],
                     "empty_map": bool(m.max() <= 0)})
    label = f"{METHOD_LABELS[ex.method]}" + ("" if ex.method == "vbp" else f" ({args.output})")
    titles = [f"{r['strategy']}: pred {r['predicted'][0]:+.0f}" for r in rows]
    fig = plot_maps(frames.frames, {label: maps}, ex, titles, shares=shares,
                    suptitle=f"{ex.name}, {frames.source}: {check.verdict.split(';')[0]}")
    fig.savefig(out / "summary.png", dpi=90)
    return {"checkpoint": str(args.checkpoint), "model_kind": ex.name, "method": ex.method, "output": args.output,
            "source": frames.source, "view": frames.view, "frames": rows,
            "randomization": {"correlation": check.correlation, "threshold": check.threshold,
                              "passed": check.passed, "verdict": check.verdict},
            "class_shares": shares.to_json(SHARE_CLASSES) if shares is not None else None,
            "class_shares_meaningful": shares.meaningful if shares is not None else None}


def print_summary(out, ex, frames, summary: dict, shares) -> None:
    from ..explain.maps import METHOD_LABELS
    from ..explain.methods import MIN_MAP_ROWS
    print(f"{ex.name}, {METHOD_LABELS[ex.method]}, {len(summary['frames'])} frames of the {frames.source}: "
          f"overlays, summary.png and explain.json written to {out}")
    print(f"method: {summary['method_choice']}")
    print(f"sanity check: {summary['randomization']['verdict']}")
    if shares is not None and not shares.meaningful:
        print(f"saliency by class: not meaningful, the map has {shares.grid[0]} row(s), fewer than {MIN_MAP_ROWS}")
    elif shares is not None:
        top = sorted(shares["all"].values(), key=lambda s: -s.saliency)[:3]
        print("most salient classes: " + "; ".join(str(s) for s in top))
