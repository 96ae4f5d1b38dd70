"""``e2e-course collect``: record an expert dataset (notebook 01)."""
from __future__ import annotations

from .common import FRAMES, PROCESSES, SEED, SIDE_OFFSET_M, add_preset, add_progress, add_scenario, add_view


def add_arguments(p) -> None:
    p.add_argument("--out", required=True, help="dataset folder (resumed if it exists)")
    p.add_argument("--frames", type=FRAMES, default=None, help="total frames wanted in --out (default: the preset's)")
    p.add_argument("--seed", type=SEED, default=0, help="first episode seed (default 0)")
    p.add_argument("--mix", default=None, metavar="LC,REC,BRK",
                   help="lane_center,recovery,braking percentages summing to 100 (default: the paper's 45,20,35)")
    p.add_argument("--labels", default="corrective", choices=["corrective", "executed"],
                   help="steering label during intended drifts (default corrective)")
    p.add_argument("--workers", type=PROCESSES, default=None,
                   help="simulator processes recording in parallel into one dataset (default: one per CPU core, "
                        "at most 4; a dataset resumes with any number)")
    p.add_argument("--frame-encoding", choices=["raw", "png"], default=None,
                   help="raw arrays (default, memory-mapped) or one PNG per frame (lossless, several times smaller)")
    p.add_argument("--side-cameras", type=SIDE_OFFSET_M, default=None, metavar="OFFSET_M",
                   help="also record from cameras OFFSET_M metres left and right (dashcam view), labelled "
                        "to steer back to the centre in 2 s, tagged side_camera (default: the preset's "
                        "side_cameras_m, none in every preset; 0 turns them off)")
    p.add_argument("--conditions", default=None, metavar="NAMES",
                   help="road and traffic conditions cycled per episode, comma-separated, from: "
                        "course, dense traffic, tight curves (default: the preset's collect_conditions; "
                        "--scenario-config settings override theirs)")
    add_view(p)
    add_preset(p)
    add_scenario(p)
    add_progress(p)


def run(args) -> int:
    import sys

    from ..evaluation.metrics import load_scenario_config
    from ..record.collect import collect
    from ..record.config import CollectConfig
    from ..record.workers import RecordingInterrupted
    config = CollectConfig.from_preset(args.preset, frames=args.frames, seed=args.seed, mix=args.mix,
                                       label_mode=args.labels, view=args.view,
                                       scenario=load_scenario_config(args.scenario_config),
                                       side_cameras=args.side_cameras, workers=args.workers,
                                       conditions=args.conditions, frame_encoding=args.frame_encoding,
                                       progress=not args.no_progress)
    try:
        r = collect(args.out, config)
    except RecordingInterrupted as stop:
        print(f"e2e-course collect: interrupted; what was written so far is kept ({args.out}; run the same "
              "command again to resume)", file=sys.stderr)
        return 128 + stop.signum
    print(f"{r.out}: {r.frames} frames ({r.new_frames} new) in {r.episodes} episodes; "
          f"per strategy {r.per_strategy}; collisions {r.collisions}, lane departures {r.lane_departures}")
    return 0
