"""Wall time of a finished Fig. 9 run, per round and stage, read from the run folder it wrote
(``e2e-course pipeline --preset laptop --iterations 3 --out runs/laptop``; notebook 04, section 6).

    python bench/fig9_time.py --run runs/laptop

A run's stages follow one another: round 0 (record, train each model, evaluate), then every mix
round (record, train, evaluate), then every DAgger round (each model's rollouts and training, then
the evaluation). A stage ends when its last file is written (a dataset's manifest, a training's
``pipeline_done.json``, the last result of an evaluation) and starts when the one before it ended;
the first starts when round 0's recorder took its lock. Training rows also give the seconds the
training itself reported. Run it on a folder no other command wrote into meanwhile.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from e2e_course.experiments.iterations import iterations_folder
from e2e_course.presets import Fig9Scope, cpu_name


def stages(root: Path, models: tuple) -> list:
    """(round, stage, file whose write ends it) in the order the run made them."""
    rows = [("round 0", "record", root / "round-0" / "data" / "manifest.json")]
    rows += [("round 0", f"train {k}", root / "round-0" / k / "pipeline_done.json") for k in models]
    rows.append(("round 0", "evaluate", root / "round-0" / "eval"))
    for way in ("mix", "dagger"):
        for r in range(1, 1 + len(list((root / way).glob("round-*")))):
            folder = root / way / f"round-{r}"
            if way == "mix":
                rows.append((f"mix {r}", "record", folder / "data" / "manifest.json"))
            for k in models:
                if way == "dagger":
                    rows.append((f"dagger {r}", f"rollouts {k}", folder / f"{k}-data" / "manifest.json"))
                rows.append((f"{way} {r}", f"train {k}", folder / k / "pipeline_done.json"))
            rows.append((f"{way} {r}", "evaluate", folder / "eval"))
    return rows


def ended(path: Path) -> float:
    if path.is_dir():                               # an evaluation: its last result file
        return max(p.stat().st_mtime for p in path.glob("*/*.json"))
    return path.stat().st_mtime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", type=Path, default=Path("runs/laptop"))
    args = ap.parse_args()
    scope = Fig9Scope()
    root = iterations_folder(args.run, scope.levels, scope.models)
    start = (root / "round-0" / "data" / ".writer.lock").stat().st_mtime
    print(f"Fig. 9 run in {root}, CPU: {cpu_name()}\n")
    print("| round | stage | wall s | training's own s |\n|---|---|---:|---:|")
    per_round, last = {}, start
    for rnd, stage, path in stages(root, scope.models):
        end = ended(path)
        own = json.loads(path.read_text())["seconds"] if path.name == "pipeline_done.json" else None
        print(f"| {rnd} | {stage} | {end - last:.0f} | {'' if own is None else f'{own:.0f}'} |")
        per_round[rnd] = per_round.get(rnd, 0.0) + end - last
        last = end
    print("\n| round | wall s |\n|---|---:|")
    for rnd, seconds in per_round.items():
        print(f"| {rnd} | {seconds:.0f} |")
    print(f"| **all** | **{last - start:.0f} ({(last - start) / 60:.1f} min)** |")


if __name__ == "__main__":
    main()
