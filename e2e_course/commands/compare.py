"""``e2e-course compare A.json B.json``: the paired difference of two evaluations on the same seeds,
with its 95 % interval, level by level (notebook 04). It needs the two results files only: the
per-episode rows and the intervals they state, no checkpoint, data or simulator."""
from __future__ import annotations


def add_arguments(p) -> None:
    p.add_argument("a", metavar="A.json", help="an `e2e-course evaluate --json` file, a pipeline's metrics.json, or "
                                             "one driver's result in a run folder (runs/PRESET/eval/LEVEL/DRIVER.json);"
                                             " the reference")
    p.add_argument("b", metavar="B.json", help="another, on the same seeds and levels")
    p.add_argument("--driver-a", default=None, help="the driver in A to compare (when A holds several)")
    p.add_argument("--driver-b", default=None, help="the driver in B to compare (when B holds several)")


def run(args) -> int:
    from ..evaluation.stats import StatsError, compare_runs
    a, b = _as_suite(_load(args.a), args.a), _as_suite(_load(args.b), args.b)
    levels_a, levels_b = _levels(a), _levels(b)
    if set(levels_a) != set(levels_b):
        raise StatsError(f"{args.a} and {args.b} hold different levels ({', '.join(levels_a)} / "
                         f"{', '.join(levels_b)}); compare evaluations of the same levels")
    for level in levels_a:
        ra, na = _driver(levels_a[level], args.driver_a, args.a)
        rb, nb = _driver(levels_b[level], args.driver_b, args.b)
        name_a, name_b = (f"{na} (A)", f"{nb} (B)") if na == nb else (na, nb)
        print(compare_runs(ra, rb, name_a=name_a, name_b=name_b))
    return 0


def _load(path) -> dict:
    import json
    from pathlib import Path

    from ..evaluation.stats import StatsError
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise StatsError(f"{path}: no such file (write one with `e2e-course evaluate ... --json {path}`)") from None
    except json.JSONDecodeError as exc:
        raise StatsError(f"{path}: not an evaluation JSON file ({exc})") from None


def _as_suite(result: dict, path) -> dict:
    """A run folder's one-driver result (``eval/LEVEL/DRIVER.json``) as a file of one level and driver."""
    from pathlib import Path
    if "per_episode" in result and "drivers" not in result:
        return {"levels": {result.get("level", "scenario"): {"drivers": {Path(path).stem: result}}}}
    return result


def _levels(result: dict) -> dict:
    """level -> that level's {"drivers": ...}, for a suite file, a pipeline's metrics.json or a one-scenario file."""
    if isinstance(result.get("suite"), dict):
        result = result["suite"]
    if "levels" in result:
        return result["levels"]
    return {result.get("level", "scenario"): result}


def _driver(level_result: dict, name, path) -> tuple[dict, str]:
    from ..evaluation.stats import StatsError
    drivers = level_result.get("drivers", {})
    if name is None:
        if not drivers:
            raise StatsError(f"{path}: holds no driver's result (expected an `e2e-course evaluate --json` file)")
        if len(drivers) != 1:
            raise StatsError(f"{path} holds drivers {', '.join(drivers)}; pick one with --driver-a/--driver-b")
        name = next(iter(drivers))
    if name not in drivers:
        raise StatsError(f"{path} has no driver {name!r} (it holds {', '.join(drivers)})")
    m = dict(drivers[name])
    m.setdefault("level", level_result.get("level") or level_result.get("settings", {}).get("level"))
    return m, name
