"""The two perception problems side by side: PilotNet learned on dashcam frames against the same
recipe on top-down (heading) frames, one preset, one run.

    nice python bench/views.py [--preset laptop] [--out runs/bench-views] [--views dashcam,heading] [--reuse runs/laptop]

For each view: the scripted expert records the preset's expert steps with the centre camera only
(side cameras exist only for the dashcam, so both views get the same driving), PilotNet trains on them
(the preset's epochs, early stopping), then drives the preset's held-out episodes (seeds from
10,000, traffic, curved course, gain 1.5, cap 60 %). Each stage resumes from ``--out``. The table
shows, per view, the collection rate, the best validation loss, time to failure, autonomy with
its 95 % bootstrap interval, failures, mean |lateral offset| and closed-loop FPS.

``--reuse RUN`` takes the dashcam side's recording and PilotNet from a pipeline run folder of
the same preset (``e2e-course pipeline`` records and trains exactly this), so only the top-down
side is recorded and trained anew; the held-out drives are done here either way.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def run_view(view: str, preset, out: Path) -> dict:
    from e2e_course.drive.backends import make_backend
    from e2e_course.record.collect import collect
    from e2e_course.drive.drivers.model import ModelDriver
    from e2e_course.evaluation.metrics import EvalConfig, evaluate, finite_json
    from e2e_course.files import atomic_write_json
    from e2e_course.learn.train import load_history, train
    done = out / view / "result.json"
    if done.is_file():
        return json.loads(done.read_text())
    t0 = time.perf_counter()
    c = collect(out / view / "data", frames=preset.collect_steps, preset=preset, view=view, side_cameras=0,
                progress=False)
    collect_s = time.perf_counter() - t0
    run = out / view / "pilotnet"
    r = train(out / view / "data", "pilotnet", run, preset=preset, resume=(run / "last.pt").exists(), progress=False,
              log=None)
    backend = make_backend("highway", view=view,
                           scenario={"vehicles_count": preset.vehicles_count, "duration": preset.eval_seconds + 5})
    m = evaluate(ModelDriver(r.best_checkpoint), backend, EvalConfig.from_preset(preset, view=view, progress=False))
    result = {"view": view, "frames": c.frames, "collect_seconds": collect_s, "best_epoch": r.best_epoch,
              "best_val_loss": r.best_val_loss, "epochs": len(load_history(run)), "metrics": m}
    atomic_write_json(done, finite_json(result))
    return result


def reuse_dashcam(run: Path, side: Path) -> None:
    """Link a pipeline run's dashcam recording and PilotNet as this bench's dashcam side."""
    for name in ("data", "pilotnet"):
        if not (run / name).is_dir():
            raise SystemExit(f"--reuse {run}: it has no {name}/ (run e2e-course pipeline there first)")
        link = side / name
        if not link.exists():
            side.mkdir(parents=True, exist_ok=True)
            link.symlink_to((run / name).resolve())


def table(results: list, preset) -> str:
    from e2e_course.evaluation.stats import intervals_of
    head = ("| view | frames | best val MSE (epoch) | median TTF (s) | autonomy % [95 % CI] | collisions | "
            "departures | mean abs lateral (m) | loop FPS |")
    rows = [f"Preset {preset.name}: {preset.eval_episodes} held-out episodes of {preset.eval_seconds:g} s", "",
            head, "|" + "---|" * 9]
    for r in results:
        m = r["metrics"]
        ci = intervals_of(m, r["view"])["autonomy_percent"]
        rows.append(f"| {r['view']} | {r['frames']} | {r['best_val_loss']:.4f} ({r['best_epoch']}) | "
                    f"{m['median_time_to_failure_s']:.0f} | {m['autonomy_percent']:.1f} [{ci.low:.1f}, {ci.high:.1f}] | "
                    f"{m['collisions']} | {m['lane_departures']} | {m['mean_abs_lateral_offset_m']:.2f} | {m['fps']:.0f} |")
    return "\n".join(rows)


def main() -> None:
    from e2e_course.presets import get_preset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="laptop")
    ap.add_argument("--out", default=None)
    ap.add_argument("--views", default="dashcam,heading")
    ap.add_argument("--reuse", default=None, metavar="RUN", help="a pipeline run folder: its data and PilotNet "
                    "are the dashcam side")
    a = ap.parse_args()
    preset = get_preset(a.preset)
    out = Path(a.out or f"runs/bench-views-{preset.name}")
    if a.reuse:
        reuse_dashcam(Path(a.reuse), out / "dashcam")
    results = [run_view(v, preset, out) for v in a.views.split(",")]
    print(table(results, preset))


if __name__ == "__main__":
    main()
