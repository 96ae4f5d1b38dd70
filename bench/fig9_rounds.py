"""A finished Fig. 9 run's numbers as the Figures page gives them: autonomy per way, model, level and
round with 95 % intervals; round 3 (the last) against round 0, paired on the same seeds; transfer
against scratch per round; and every step from one round to the next, paired (notebook 04, section 6).

    python bench/fig9_rounds.py --run runs/laptop

Reads the evaluations ``e2e-course pipeline --preset laptop --iterations 3 --out runs/laptop`` wrote;
drives nothing.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from e2e_course.evaluation.stats import compare_runs, intervals_of
from e2e_course.experiments.iterations import iterations_folder, round_folder
from e2e_course.presets import get_preset
from e2e_course.report.figures import display_name
from e2e_course.sim.scenarios import level_names


def signed(d) -> str:
    """A paired difference as +1.3 [+0.0, +4.0]."""
    return "{:+.1f} [{:+.1f}, {:+.1f}]".format(*(round(x, 1) + 0 for x in (d.estimate, d.low, d.high)))


def autonomy(result: dict) -> str:
    i = intervals_of(result)["autonomy_percent"]
    value = f"{result['autonomy_percent']:.1f}"
    return value if i.low == i.high else f"{value} [{i.low:.1f}, {i.high:.1f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", type=Path, default=Path("runs/laptop"))
    args = ap.parse_args()
    preset = get_preset(json.loads((args.run / "preset.json").read_text())["preset"])
    scope = preset.fig9
    root = iterations_folder(args.run, scope.levels, scope.models)
    levels, rounds = level_names(scope.levels), scope.rounds

    def result(way, r, level, kind):
        return json.loads((round_folder(args.run, root, preset, way, r) / "eval" / level / f"{kind}.json").read_text())

    series = [(way, kind, level) for way in scope.ways for kind in scope.models for level in levels]
    head = " | ".join(f"round {r}" for r in range(rounds + 1))
    print(f"Fig. 9 of {root}: autonomy %, 95 % intervals over episodes\n\n| way | model | level | {head} |\n"
          "|---|---|---|" + "---|" * (rounds + 1))
    for way, kind, level in series:
        cells = " | ".join(autonomy(result(way, r, level, kind)) for r in range(rounds + 1))
        print(f"| {way} | {display_name(kind)} | `{level}` | {cells} |")
    print(f"\nRound {rounds} against round 0, paired\n\n| way | model | level | autonomy | time to failure (s) |\n"
          "|---|---|---|---|---|")
    for way, kind, level in series:
        d = compare_runs(result(way, 0, level, kind), result(way, rounds, level, kind)).differences
        print(f"| {way} | {display_name(kind)} | `{level}` | {signed(d['autonomy_percent'].difference)} | "
              f"{signed(d['time_to_failure_s'].difference)} |")
    if len(scope.models) > 1:
        a, b = scope.models[:2]
        print(f"\n{display_name(b)} minus {display_name(a)}, autonomy, paired per round\n\n| way | level | {head} |\n"
              "|---|---|" + "---|" * (rounds + 1))
        for way in scope.ways:
            for level in levels:
                cells = []
                for r in range(rounds + 1):
                    c = compare_runs(result(way, r, level, a), result(way, r, level, b)).differences["autonomy_percent"]
                    cells.append(signed(c.difference) + ("" if c.verdict.startswith("no measurable") else " *"))
                print(f"| {way} | {level} | " + " | ".join(cells) + " |")
        print("(* the interval excludes 0)")
    steps, down, measurably = 0, 0, []
    for way, kind, level in series:
        for r in range(1, rounds + 1):
            before, after = result(way, r - 1, level, kind), result(way, r, level, kind)
            c = compare_runs(before, after).differences["autonomy_percent"]
            steps, down = steps + 1, down + (round(c.difference.estimate, 6) < 0)     # float noise is no step
            if c.difference.high < 0:
                measurably.append(f"{way} {display_name(kind)} `{level}` round {r - 1} to {r}: {signed(c.difference)}")
    print(f"\nRound to round: {steps} steps, {down} down in the estimate, {len(measurably)} measurably down")
    for line in measurably:
        print("- " + line)


if __name__ == "__main__":
    main()
