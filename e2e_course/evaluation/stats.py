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
from dataclasses import asdict, dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy import stats as _scipy_stats

from ..drive.loop import autonomy_percent
from ..errors import CourseError

DEFAULT_RESAMPLES = 9999
SUMMARY_METRICS = ("mean_time_to_failure_s", "median_time_to_failure_s", "autonomy_percent")
COMPARED_METRICS = ("time_to_failure_s", "autonomy_percent")
_STATISTICS = {"mean": np.mean, "median": np.median}
_DEGENERATE = getattr(_scipy_stats, "DegenerateDataWarning", RuntimeWarning)
# scipy >= 1.15 names the generator ``rng``; older versions call it ``random_state``
_RNG_ARG = "rng" if "rng" in inspect.signature(_scipy_stats.bootstrap).parameters else "random_state"


class StatsError(CourseError, ValueError):
    """Data the statistics cannot be computed from (empty, NaN, mismatched runs)."""


# -- how intervals are drawn ---------------------------------------------------------------
@dataclass(frozen=True)
class Bootstrap:
    """How an interval is drawn: ``confidence``, ``resamples`` of the episodes, the generator's
    ``seed`` (the same seed gives the same interval) and scipy's ``method`` (BCa or percentile)."""

    confidence: float = 0.95
    resamples: int = DEFAULT_RESAMPLES
    seed: int = 0
    method: str = "BCa"

    def __post_init__(self):
        if not 0 < self.confidence < 1:
            raise StatsError(f"confidence must lie strictly between 0 and 1 (e.g. 0.95), got {self.confidence!r}")
        if int(self.resamples) != self.resamples or self.resamples < 1:
            raise StatsError(f"resamples must be a whole number >= 1, got {self.resamples!r}")

    def to_dict(self) -> dict:
        """What a results file states about its intervals."""
        return {"method": self.method, "confidence": self.confidence, "resamples": int(self.resamples),
                "seed": self.seed, "over": "episodes"}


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

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "interval") -> "Interval":
        """An interval as a results file holds it (``estimate``, ``low``, ``high``, ...)."""
        try:
            return cls(**{k: d[k] for k in ("estimate", "low", "high")},
                       **{k: d[k] for k in ("confidence", "n", "unit") if k in d})
        except (KeyError, TypeError):
            raise StatsError(f"{where}: expected an interval with estimate, low and high, got {d!r}") from None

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


# -- the bootstrap ------------------------------------------------------------------------------
def _bootstrap(data: tuple[np.ndarray, ...], statistic: Callable, bootstrap: Bootstrap, unit: str) -> Interval:
    """scipy's bootstrap over episodes (the arrays of ``data`` resampled together), degenerate
    cases answered without NaN or warnings."""
    confidence = bootstrap.confidence
    n = len(data[0])
    estimate = float(statistic(*data))
    if n == 1 or all(np.all(d == d[0]) for d in data):
        return Interval(estimate, estimate, estimate, confidence, n, unit)
    kwargs = dict(confidence_level=confidence, method=bootstrap.method, paired=len(data) > 1,
                  vectorized=_takes_axis(statistic))
    with warnings.catch_warnings():
        # BCa warns on degenerate distributions; both cases are answered below
        warnings.simplefilter("ignore", _DEGENERATE)
        warnings.simplefilter("ignore", RuntimeWarning)
        res = _scipy_stats.bootstrap(data, statistic, n_resamples=int(bootstrap.resamples),
                                     **{_RNG_ARG: np.random.default_rng(bootstrap.seed)}, **kwargs)
        spread = float(np.ptp(res.bootstrap_distribution))
        if spread <= 1e-12 * max(1.0, abs(estimate)):
            return Interval(estimate, estimate, estimate, confidence, n, unit)
        low, high = res.confidence_interval
        if not (np.isfinite(low) and np.isfinite(high)):
            kwargs["method"] = "percentile"      # BCa undefined (flat jackknife): same resamples
            low, high = _scipy_stats.bootstrap(data, statistic, n_resamples=0, bootstrap_result=res,
                                               **kwargs).confidence_interval
    return Interval(estimate, float(low), float(high), confidence, n, unit)


def bootstrap_interval(values, statistic="mean", bootstrap: Bootstrap = Bootstrap(), unit: str = "") -> Interval:
    """``statistic`` ("mean", "median" or a callable ``f(x, axis=-1)``) of per-episode ``values``
    with its bootstrap interval; the same ``bootstrap.seed`` gives the same interval."""
    return _bootstrap((_values(values, "values"),), _statistic(statistic), bootstrap, unit)


def pooled_autonomy(failures, elapsed, axis=-1):
    """Autonomy of a set of episodes: the loop's rule on the sums of their failures and elapsed time."""
    return autonomy_percent(np.sum(failures, axis=axis), np.sum(elapsed, axis=axis))


def autonomy_interval(failures, elapsed_s, bootstrap: Bootstrap = Bootstrap()) -> Interval:
    """PilotNet's autonomy over the whole set of episodes (a ratio of sums, not a mean of
    per-episode values) with an interval that resamples (failures, elapsed) episode pairs."""
    f, e = _values(failures, "failures"), _values(elapsed_s, "elapsed_s")
    _same_length(f, e, "failures and elapsed_s")
    if np.any(f < 0) or np.any(e < 0):
        raise StatsError("failures and elapsed_s must not be negative")
    return _bootstrap((f, e), pooled_autonomy, bootstrap, "%")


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


def paired_difference(a, b, statistic="mean", bootstrap: Bootstrap = Bootstrap(), name_a: str = "A",
                      name_b: str = "B", unit: str = "") -> PairedDifference:
    """``statistic(b) - statistic(a)`` for two drivers on the same seeds (``a[i]``, ``b[i]``:
    seed ``i``), resampling seeds so each pair stays together."""
    a, b = _values(a, name_a), _values(b, name_b)
    _same_length(a, b, f"{name_a} and {name_b}")
    stat = _statistic(statistic)
    if np.array_equal(a, b):              # identical runs: exactly no difference
        est = float(stat(b) - stat(a))
        d = Interval(est, est, est, bootstrap.confidence, len(a), unit)
    else:
        d = _bootstrap((a, b), _difference_stat(stat), bootstrap, unit)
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
    """Each episode's failures as the loop counted them (its summary's rule, takeovers included)."""
    return _column(rows, "failures", name)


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
                 statistic="mean", name_a: str = "A", name_b: str = "B",
                 bootstrap: Bootstrap = Bootstrap()) -> Comparison:
    """Compare two ``evaluate()`` results paired by seed; refuses runs on other seeds or levels.
    (A JSON file of ``e2e-course evaluate`` with one driver is accepted too.)

    ``metric``: the per-episode key(s) to test (default time to failure and per-episode
    autonomy). The level's autonomy of each run is the ratio over all its episodes, as its
    file states it when drawn the same way (else computed from its episodes)."""
    run_a, run_b = _unwrap(run_a, name_a), _unwrap(run_b, name_b)
    rows_a, rows_b = _rows(run_a, name_a), _rows(run_b, name_b)
    seeds_a, seeds_b = [r.get("seed") for r in rows_a], [r.get("seed") for r in rows_b]
    _check_same_seeds(seeds_a, seeds_b, name_a, name_b)
    _check_same_level(run_a, run_b, name_a, name_b)
    metrics = (metric,) if isinstance(metric, str) else tuple(metric)
    diffs = {m: paired_difference(_column(rows_a, m, name_a), _column(rows_b, m, name_b), statistic,
                                  bootstrap, name_a, name_b, _unit(m))
             for m in metrics}
    autonomy = {n: _stated(run, bootstrap).get("autonomy_percent")
                or autonomy_interval(_failures(_rows(run, n), n), _column(_rows(run, n), "duration_s", n), bootstrap)
                for n, run in ((name_a, run_a), (name_b, run_b))}
    return Comparison(run_a.get("level"), tuple(seeds_a), name_a, name_b, diffs, autonomy,
                      _settings_notes(run_a, run_b, name_a, name_b))


def summarise(result: Mapping, bootstrap: Bootstrap = Bootstrap()) -> dict:
    """Mean and median time to failure and the level's autonomy of one ``evaluate()`` result,
    each an :class:`Interval`; a mapping ``{driver name: result}`` (or the JSON file of
    ``e2e-course evaluate``, ``{"drivers": {...}}``) gives one such dict per driver."""
    if isinstance(result, Mapping) and "per_episode" not in result:
        result = result.get("drivers", result)          # the JSON file e2e-course evaluate writes
        if not result:
            raise StatsError("summarise: nothing to summarise (pass an evaluate() result or {name: result})")
        return {name: summarise(r, bootstrap) for name, r in result.items()}
    rows = _rows(result, "result")
    ttf = _column(rows, "time_to_failure_s", "result")
    return {
        "mean_time_to_failure_s": bootstrap_interval(ttf, "mean", bootstrap, unit="s"),
        "median_time_to_failure_s": bootstrap_interval(ttf, "median", bootstrap, unit="s"),
        "autonomy_percent": autonomy_interval(_failures(rows, "result"), _column(rows, "duration_s", "result"),
                                              bootstrap),
    }


# -- intervals in results files ---------------------------------------------------------------
def with_intervals(result: dict, bootstrap: Bootstrap = Bootstrap()) -> dict:
    """``result`` (``aggregate``'s dict) with its summaries' intervals and how they were drawn, so
    a results file carries them (``intervals``: metric -> estimate, low, high, ...; ``bootstrap``)."""
    intervals = summarise(result, bootstrap) if result.get("per_episode") else {}
    return {**result, "intervals": {k: iv.to_dict() for k, iv in intervals.items()},
            "bootstrap": bootstrap.to_dict()}


def _stated(result: Mapping, bootstrap: Bootstrap | None = None) -> dict:
    """The intervals a result states (drawn as ``bootstrap`` says, when given), as Intervals."""
    if bootstrap is not None and result.get("bootstrap") != bootstrap.to_dict():
        return {}
    return {k: Interval.from_dict(v, f"intervals.{k}") for k, v in (result.get("intervals") or {}).items()}


def intervals_of(result: Mapping, name: str = "result") -> dict:
    """metric -> :class:`Interval` as a results file states them (what the report and figures show);
    a result written without them (an older file) is refused, naming it."""
    stated = _stated(result)
    missing = [m for m in SUMMARY_METRICS if m not in stated]
    if missing:
        raise StatsError(f"{name}: states no interval for {', '.join(missing)} (written by an older e2e-course?); "
                         "evaluate it again")
    return stated
