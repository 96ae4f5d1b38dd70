"""Statistics a learner can trust: bootstrap intervals over evaluation episodes (notebook 04).

Ten episodes are a small sample: "PilotNet 48 s, VGG-19 55 s" may be noise. Every number
here comes with a bootstrap interval over *episodes* (the unit that is independent), and
two drivers driven on the same seeds are compared *paired*, seed by seed, which removes
the variation between seeds (an easy seed is easy for both drivers).

The resampling is :func:`scipy.stats.bootstrap` (BCa by default; tested with scipy 1.10.1
and 1.17.1). Three things it does not do are handled here: one episode or constant data
(scipy refuses n=1 and BCa returns NaN with a warning) give a zero-width interval at the
value; a bootstrap distribution with no spread (identical runs, a constant paired shift,
no failures at all) gives a zero-width interval too; and where BCa is undefined although
the distribution has spread (a median with many ties: BCa's jackknife is flat) the
percentile interval of the same resamples is used.
"""
from __future__ import annotations

import inspect
import math
import warnings
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy import stats as _scipy_stats

from ..errors import CourseError
from ..presets import INTERVENTION_COST_S

DEFAULT_RESAMPLES = 9999
COMPARED_METRICS = ("time_to_failure_s", "autonomy_percent")
_STATISTICS = {"mean": np.mean, "median": np.median}
_DEGENERATE = getattr(_scipy_stats, "DegenerateDataWarning", RuntimeWarning)
# scipy >= 1.15 names the generator ``rng``; older versions call it ``random_state``
_RNG_ARG = "rng" if "rng" in inspect.signature(_scipy_stats.bootstrap).parameters else "random_state"


class StatsError(CourseError, ValueError):
    """Data the statistics cannot be computed from (empty, NaN, mismatched runs)."""


# -- the interval --------------------------------------------------------------------------
@dataclass(frozen=True)
class Interval:
    """An estimate with its bootstrap confidence interval over ``n`` episodes."""

    estimate: float
    low: float
    high: float
    confidence: float = 0.95
    n: int = 0
    unit: str = ""

    def covers(self, x: float) -> bool:
        return self.low <= x <= self.high

    @property
    def width(self) -> float:
        return self.high - self.low

    def __str__(self) -> str:
        d = _decimals(self.width, self.estimate)
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.estimate:.{d}f}{unit} [{self.low:.{d}f}, {self.high:.{d}f}]"


def _decimals(width: float, value: float) -> int:
    """One decimal for seconds and percentages; more where the interval is narrower than 1."""
    scale = width if width > 0 else abs(value)
    if scale == 0 or scale >= 1:
        return 1
    return min(4, 1 - math.floor(math.log10(scale)))


# -- inputs ------------------------------------------------------------------------------------
def _values(x, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise StatsError(f"{what}: expected one value per episode (a 1-D sequence), got shape {a.shape}")
    if a.size == 0:
        raise StatsError(f"{what}: no episodes (an interval needs at least one value)")
    if not np.all(np.isfinite(a)):
        raise StatsError(f"{what}: contains NaN or infinite values at episodes {np.flatnonzero(~np.isfinite(a)).tolist()}")
    return a


def _same_length(a: np.ndarray, b: np.ndarray, what: str) -> None:
    if len(a) != len(b):
        raise StatsError(f"{what}: {len(a)} values against {len(b)}; a paired comparison needs one value "
                         "per seed on both sides (same seeds, same order)")


def _statistic(statistic) -> Callable:
    if callable(statistic):
        return statistic
    try:
        return _STATISTICS[statistic]
    except (KeyError, TypeError):
        raise StatsError(f"statistic must be 'mean', 'median' or a callable, got {statistic!r}") from None


def _takes_axis(f: Callable) -> bool:
    try:
        return "axis" in inspect.signature(f).parameters
    except (TypeError, ValueError):      # some builtins have no signature: call them per resample
        return False


def _check_settings(confidence: float, n_resamples: int) -> None:
    if not 0 < confidence < 1:
        raise StatsError(f"confidence must lie strictly between 0 and 1 (e.g. 0.95), got {confidence!r}")
    if int(n_resamples) != n_resamples or n_resamples < 1:
        raise StatsError(f"n_resamples must be a whole number >= 1, got {n_resamples!r}")


# -- the bootstrap ------------------------------------------------------------------------------
def _bootstrap(data: tuple[np.ndarray, ...], statistic: Callable, confidence: float, n_resamples: int,
               seed, method: str, unit: str) -> Interval:
    """scipy's bootstrap over episodes (the arrays of ``data`` resampled together), degenerate
    cases answered without NaN or warnings."""
    _check_settings(confidence, n_resamples)
    n = len(data[0])
    estimate = float(statistic(*data))
    if n == 1 or all(np.all(d == d[0]) for d in data):
        return Interval(estimate, estimate, estimate, confidence, n, unit)
    kwargs = dict(confidence_level=confidence, method=method, paired=len(data) > 1,
                  vectorized=_takes_axis(statistic))
    with warnings.catch_warnings():
        # BCa warns on degenerate distributions; both cases are answered below
        warnings.simplefilter("ignore", _DEGENERATE)
        warnings.simplefilter("ignore", RuntimeWarning)
        res = _scipy_stats.bootstrap(data, statistic, n_resamples=int(n_resamples),
                                     **{_RNG_ARG: np.random.default_rng(seed)}, **kwargs)
        spread = float(np.ptp(res.bootstrap_distribution))
        if spread <= 1e-12 * max(1.0, abs(estimate)):
            return Interval(estimate, estimate, estimate, confidence, n, unit)
        low, high = res.confidence_interval
        if not (np.isfinite(low) and np.isfinite(high)):
            kwargs["method"] = "percentile"      # BCa undefined (flat jackknife): same resamples
            low, high = _scipy_stats.bootstrap(data, statistic, n_resamples=0, bootstrap_result=res,
                                               **kwargs).confidence_interval
    return Interval(estimate, float(low), float(high), confidence, n, unit)


def bootstrap_interval(values, statistic="mean", confidence: float = 0.95,
                       n_resamples: int = DEFAULT_RESAMPLES, seed=0, method: str = "BCa",
                       unit: str = "") -> Interval:
    """``statistic`` ("mean", "median" or a callable ``f(x, axis=-1)``) of per-episode ``values``
    with its bootstrap interval; the same ``seed`` gives the same interval."""
    return _bootstrap((_values(values, "values"),), _statistic(statistic), confidence, n_resamples,
                      seed, method, unit)


def autonomy_stat(cost_s: float = INTERVENTION_COST_S) -> Callable:
    """Autonomy of a set of episodes: ``(1 - sum(failures) * cost / sum(elapsed)) * 100``, floored at 0."""
    def autonomy(failures, elapsed, axis=-1):
        f, e = np.sum(failures, axis=axis), np.sum(elapsed, axis=axis)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (1.0 - f * cost_s / e) * 100.0
        return np.where(e > 0, np.maximum(a, 0.0), 0.0)
    return autonomy


def autonomy_interval(failures, elapsed_s, cost_s: float = INTERVENTION_COST_S, confidence: float = 0.95,
                      n_resamples: int = DEFAULT_RESAMPLES, seed=0, method: str = "BCa") -> Interval:
    """PilotNet's autonomy over the whole set of episodes (a ratio of sums, not a mean of
    per-episode values) with an interval that resamples (failures, elapsed) episode pairs."""
    f, e = _values(failures, "failures"), _values(elapsed_s, "elapsed_s")
    _same_length(f, e, "failures and elapsed_s")
    if np.any(f < 0) or np.any(e < 0):
        raise StatsError("failures and elapsed_s must not be negative")
    if not cost_s > 0:
        raise StatsError(f"cost_s must be positive, got {cost_s!r}")
    return _bootstrap((f, e), autonomy_stat(cost_s), confidence, n_resamples, seed, method, "%")


# -- two drivers on the same seeds -------------------------------------------------------------
@dataclass(frozen=True)
class PairedDifference:
    """``b - a`` of a statistic over the same seeds, its interval, and a sentence saying it."""

    difference: Interval
    verdict: str
    name_a: str = "A"
    name_b: str = "B"
    statistic: str = "mean"

    @property
    def estimate(self) -> float:
        return self.difference.estimate

    @property
    def measurable(self) -> bool:
        """True when the interval excludes 0 (never from one seed)."""
        return self.difference.n > 1 and not self.difference.covers(0.0)

    def __str__(self) -> str:
        return self.verdict


def _verdict(d: Interval, name_a: str, name_b: str) -> str:
    if d.n == 1 and d.estimate != 0:        # a zero-width interval from one seed says nothing
        return f"one seed only ({name_b} - {name_a} = {d}): drive more episodes to measure a difference"
    if d.covers(0.0):
        return "no measurable difference"
    sign = 1.0 if d.estimate > 0 else -1.0
    size = Interval(abs(d.estimate), *sorted((sign * d.low, sign * d.high)), d.confidence, d.n, d.unit)
    return f"{name_b} is {'higher' if sign > 0 else 'lower'} than {name_a} by {size}"


def _difference_stat(statistic: Callable) -> Callable:
    if _takes_axis(statistic):
        def diff(a, b, axis=-1):
            return statistic(b, axis=axis) - statistic(a, axis=axis)
    else:
        def diff(a, b):
            return statistic(b) - statistic(a)
    return diff


def paired_difference(a, b, statistic="mean", confidence: float = 0.95,
                      n_resamples: int = DEFAULT_RESAMPLES, seed=0, method: str = "BCa",
                      name_a: str = "A", name_b: str = "B", unit: str = "") -> PairedDifference:
    """``statistic(b) - statistic(a)`` for two drivers on the same seeds (``a[i]``, ``b[i]``:
    seed ``i``), resampling seeds so each pair stays together."""
    a, b = _values(a, name_a), _values(b, name_b)
    _same_length(a, b, f"{name_a} and {name_b}")
    stat = _statistic(statistic)
    if np.array_equal(a, b):              # identical runs: exactly no difference
        _check_settings(confidence, n_resamples)
        est = float(stat(b) - stat(a))
        d = Interval(est, est, est, confidence, len(a), unit)
    else:
        d = _bootstrap((a, b), _difference_stat(stat), confidence, n_resamples, seed, method, unit)
    name = statistic if isinstance(statistic, str) else getattr(statistic, "__name__", "statistic")
    return PairedDifference(d, _verdict(d, name_a, name_b), name_a, name_b, name)


# -- evaluation results --------------------------------------------------------------------------
def _unit(metric: str) -> str:
    for suffix, unit in (("_s", "s"), ("_percent", "%"), ("_m", "m"), ("_mps", "m/s"), ("_ms", "ms")):
        if metric.endswith(suffix):
            return unit
    return ""


def _unwrap(run: Mapping, name: str) -> Mapping:
    """One driver's result from the JSON ``e2e-course evaluate`` writes (``{"drivers": {..}, "settings": ..}``)."""
    if not isinstance(run, Mapping) or "per_episode" in run or "drivers" not in run:
        return run
    drivers = run["drivers"]
    if len(drivers) != 1:
        raise StatsError(f"run {name} holds {len(drivers)} drivers ({', '.join(map(str, drivers))}); "
                         "pass one of them: run['drivers'][name]")
    inner = dict(next(iter(drivers.values())))
    for key in ("level", "settings"):
        if key in run:
            inner.setdefault(key, run[key])
    return inner


def _rows(run: Mapping, name: str) -> list[dict]:
    rows = run.get("per_episode") if isinstance(run, Mapping) else None
    if not rows:
        raise StatsError(f"run {name}: no 'per_episode' rows; pass the dict evaluate() returns")
    return rows


def _column(rows: list[dict], key: str, name: str) -> np.ndarray:
    try:
        return _values([r[key] for r in rows], f"run {name}: {key}")
    except KeyError:
        raise StatsError(f"run {name}: per-episode rows have no {key!r} (keys: {sorted(rows[0])})") from None


def _failures(rows: list[dict], name: str) -> np.ndarray:
    return sum(_column(rows, k, name) for k in ("collisions", "lane_departures", "driver_failures"))


def _check_same_seeds(sa: list, sb: list, na: str, nb: str) -> None:
    for seeds, n in ((sa, na), (sb, nb)):
        if len(set(seeds)) != len(seeds):
            repeated = sorted({s for s in seeds if seeds.count(s) > 1})
            raise StatsError(f"run {n}: seeds {repeated} appear more than once")
    if set(sa) != set(sb):
        only_a, only_b = sorted(set(sa) - set(sb)), sorted(set(sb) - set(sa))
        raise StatsError(f"runs {na} and {nb} were driven on different seeds (only in {na}: {only_a[:5]}, "
                         f"only in {nb}: {only_b[:5]}); evaluate both with the same seed= and episodes=")
    if sa != sb:
        raise StatsError(f"runs {na} and {nb} have the same seeds in a different order; a paired "
                         "comparison matches episode i of one with episode i of the other")


def _check_same_level(run_a: Mapping, run_b: Mapping, na: str, nb: str) -> None:
    la, lb = run_a.get("level"), run_b.get("level")
    if la != lb:
        raise StatsError(f"runs {na} and {nb} were driven on different levels ({na}: {la!r}, {nb}: {lb!r}); "
                         "compare drivers on one level at a time")


def _settings_notes(run_a: Mapping, run_b: Mapping, na: str, nb: str) -> tuple[str, ...]:
    sa, sb = run_a.get("settings"), run_b.get("settings")
    if not isinstance(sa, Mapping) or not isinstance(sb, Mapping):
        return ()
    differ = sorted(k for k in set(sa) | set(sb) if sa.get(k) != sb.get(k))
    return (f"settings differ between {na} and {nb}: {', '.join(map(str, differ))}",) if differ else ()


@dataclass(frozen=True)
class Comparison:
    """Two evaluation results on the same seeds and level: paired differences per metric and
    each run's autonomy over the whole level (the ratio, as ``aggregate`` reports it)."""

    level: str | None
    seeds: tuple
    name_a: str
    name_b: str
    differences: dict = field(default_factory=dict)     # metric -> PairedDifference (b - a)
    autonomy: dict = field(default_factory=dict)        # run name -> Interval (ratio autonomy)
    notes: tuple = ()

    def __str__(self) -> str:
        head = f"{self.name_b} vs {self.name_a} on {len(self.seeds)} seeds" + \
            (f", level {self.level}" if self.level else "")
        lines = [head]
        lines += [f"  {m}: {d.verdict} (difference {d.difference})" for m, d in self.differences.items()]
        lines += [f"  autonomy over the level, {n}: {i}" for n, i in self.autonomy.items()]
        return "\n".join(lines + [f"  note: {t}" for t in self.notes])


def compare_runs(run_a: Mapping, run_b: Mapping, metric: str | Sequence[str] = COMPARED_METRICS,
                 statistic="mean", name_a: str = "A", name_b: str = "B", confidence: float = 0.95,
                 n_resamples: int = DEFAULT_RESAMPLES, seed=0, method: str = "BCa",
                 cost_s: float = INTERVENTION_COST_S) -> Comparison:
    """Compare two ``evaluate()`` results paired by seed; refuses runs on other seeds or levels.
    (A JSON file of ``e2e-course evaluate`` with one driver is accepted too.)

    ``metric``: the per-episode key(s) to test (default time to failure and per-episode
    autonomy). The level's autonomy of each run is the ratio over all its episodes."""
    run_a, run_b = _unwrap(run_a, name_a), _unwrap(run_b, name_b)
    rows_a, rows_b = _rows(run_a, name_a), _rows(run_b, name_b)
    seeds_a, seeds_b = [r.get("seed") for r in rows_a], [r.get("seed") for r in rows_b]
    _check_same_seeds(seeds_a, seeds_b, name_a, name_b)
    _check_same_level(run_a, run_b, name_a, name_b)
    metrics = (metric,) if isinstance(metric, str) else tuple(metric)
    diffs = {m: paired_difference(_column(rows_a, m, name_a), _column(rows_b, m, name_b), statistic,
                                  confidence, n_resamples, seed, method, name_a, name_b, _unit(m))
             for m in metrics}
    autonomy = {n: autonomy_interval(_failures(rows, n), _column(rows, "duration_s", n), cost_s,
                                     confidence, n_resamples, seed, method)
                for n, rows in ((name_a, rows_a), (name_b, rows_b))}
    return Comparison(run_a.get("level"), tuple(seeds_a), name_a, name_b, diffs, autonomy,
                      _settings_notes(run_a, run_b, name_a, name_b))


def summarise(result: Mapping, confidence: float = 0.95, n_resamples: int = DEFAULT_RESAMPLES, seed=0,
              method: str = "BCa", cost_s: float = INTERVENTION_COST_S) -> dict:
    """Mean and median time to failure and the level's autonomy of one ``evaluate()`` result,
    each an :class:`Interval`; a mapping ``{driver name: result}`` (or the JSON file of
    ``e2e-course evaluate``, ``{"drivers": {...}}``) gives one such dict per driver."""
    if isinstance(result, Mapping) and "per_episode" not in result:
        result = result.get("drivers", result)          # the JSON file e2e-course evaluate writes
        if not result:
            raise StatsError("summarise: nothing to summarise (pass an evaluate() result or {name: result})")
        return {name: summarise(r, confidence, n_resamples, seed, method, cost_s) for name, r in result.items()}
    rows = _rows(result, "result")
    ttf = _column(rows, "time_to_failure_s", "result")
    opts = dict(confidence=confidence, n_resamples=n_resamples, seed=seed, method=method)
    return {
        "mean_time_to_failure_s": bootstrap_interval(ttf, "mean", unit="s", **opts),
        "median_time_to_failure_s": bootstrap_interval(ttf, "median", unit="s", **opts),
        "autonomy_percent": autonomy_interval(_failures(rows, "result"), _column(rows, "duration_s", "result"),
                                              cost_s, **opts),
    }
