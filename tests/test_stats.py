"""Known answers for the bootstrap statistics of notebook 04 (e2e_course.evaluation.stats)."""
import math
import warnings

import numpy as np
import pytest

from e2e_course.evaluation.stats import (
    Bootstrap,
    Interval,
    StatsError,
    autonomy_interval,
    bootstrap_interval,
    compare_runs,
    paired_difference,
    summarise,
)

FAST = Bootstrap(resamples=2000)          # plenty for these checks, quick on a shared CPU


def run(ttf, failures=None, duration=60.0, seeds=None, level=None):
    """An evaluate()-shaped result: one row per episode."""
    n = len(ttf)
    failures = [0] * n if failures is None else failures
    seeds = list(range(10_000, 10_000 + n)) if seeds is None else seeds
    rows = [{"seed": s, "time_to_failure_s": float(t), "duration_s": duration, "collisions": int(f),
             "lane_departures": 0, "driver_failures": 0, "interventions": 0, "failures": int(f),
             "autonomy_percent": max(0.0, (1 - f * 6.0 / duration) * 100)}
            for s, t, f in zip(seeds, ttf, failures)]
    out = {"episodes": n, "per_episode": rows}
    if level is not None:
        out["level"] = level
    return out


@pytest.fixture(autouse=True)
def no_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # degenerate cases must not warn (scipy's BCa does)
        yield


def test_interval_basics():
    i = Interval(62.3, 48.1, 75.0, 0.95, 10, "s")
    assert str(i) == "62.3 s [48.1, 75.0]"
    assert i.covers(50) and not i.covers(80) and i.width == pytest.approx(26.9)
    with pytest.raises(AttributeError):
        i.low = 0


@pytest.mark.parametrize("values", [[42.0] * 12, [7.5]])
def test_constant_data_and_one_episode_give_zero_width(values):
    for stat in ("mean", "median"):
        i = bootstrap_interval(values, stat, bootstrap=FAST)
        assert (i.estimate, i.low, i.high, i.width) == (values[0], values[0], values[0], 0.0)
        assert i.n == len(values)


def test_empty_and_bad_input_are_refused():
    with pytest.raises(StatsError, match="no episodes"):
        bootstrap_interval([])
    with pytest.raises(StatsError, match="NaN"):
        bootstrap_interval([1.0, float("nan")])
    with pytest.raises(StatsError, match="statistic"):
        bootstrap_interval([1.0, 2.0], "mode")
    with pytest.raises(StatsError, match="confidence"):
        Bootstrap(confidence=95)
    with pytest.raises(StatsError, match="resamples"):
        Bootstrap(resamples=0)


def test_mean_interval_of_a_large_normal_sample_matches_the_textbook():
    x = np.random.default_rng(7).normal(50.0, 10.0, 400)
    i = bootstrap_interval(x, bootstrap=FAST)
    half = 1.96 * x.std(ddof=1) / math.sqrt(len(x))
    assert i.estimate == pytest.approx(x.mean())
    assert i.low == pytest.approx(x.mean() - half, abs=0.15 * half)
    assert i.high == pytest.approx(x.mean() + half, abs=0.15 * half)
    assert i.width == pytest.approx(2 * half, rel=0.15)


def test_median_and_callable_statistics():
    x = np.random.default_rng(1).exponential(30.0, 60)
    med = bootstrap_interval(x, "median", bootstrap=FAST)
    assert med.estimate == pytest.approx(np.median(x)) and med.low < med.estimate < med.high
    p90 = bootstrap_interval(x, lambda v, axis=-1: np.percentile(v, 90, axis=axis), bootstrap=FAST)
    assert p90.estimate == pytest.approx(np.percentile(x, 90)) and p90.width > 0


def test_median_with_many_ties_falls_back_to_a_finite_interval():
    ttf = [60.0] * 7 + [12.0, 30.0, 45.0]        # most episodes never fail: BCa's jackknife is flat
    i = bootstrap_interval(ttf, "median", bootstrap=FAST)
    assert i.estimate == 60.0 and math.isfinite(i.low) and i.low < 60.0 and i.high == 60.0


def test_same_seed_same_interval_other_seed_other_interval():
    x = np.random.default_rng(3).normal(40, 12, 25)
    assert bootstrap_interval(x, bootstrap=Bootstrap(confidence=0.95, resamples=2000, seed=5)) == \
        bootstrap_interval(x, bootstrap=Bootstrap(resamples=2000, seed=5))
    assert bootstrap_interval(x, bootstrap=Bootstrap(resamples=2000, seed=5)) != \
        bootstrap_interval(x, bootstrap=Bootstrap(resamples=2000, seed=6))
    a, b = x, x + np.random.default_rng(4).normal(2, 3, 25)
    assert paired_difference(a, b, bootstrap=Bootstrap(resamples=2000, seed=1)) == \
        paired_difference(a, b, bootstrap=Bootstrap(resamples=2000, seed=1))


def test_autonomy_without_failures_is_exactly_100():
    i = autonomy_interval([0, 0, 0, 0], [60.0, 55.0, 60.0, 41.0], bootstrap=FAST)
    assert (i.estimate, i.low, i.high) == (100.0, 100.0, 100.0)
    assert str(i) == "100.0 % [100.0, 100.0]"


def test_autonomy_is_the_ratio_over_all_episodes_floored_at_zero():
    f, e = [0, 1, 3, 0, 2], [60.0, 60.0, 30.0, 60.0, 60.0]
    i = autonomy_interval(f, e, bootstrap=FAST)
    assert i.estimate == pytest.approx((1 - 6 * 6.0 / 270.0) * 100)     # not the mean of per-episode values
    assert i.low < i.estimate < i.high <= 100.0
    assert autonomy_interval([20, 30], [60.0, 60.0], bootstrap=FAST).estimate == 0.0
    with pytest.raises(StatsError, match="paired"):
        autonomy_interval([0, 1], [60.0])


def test_identical_runs_differ_by_exactly_zero():
    a = np.random.default_rng(0).normal(40, 15, 20)
    for stat in ("mean", "median"):
        d = paired_difference(a, a.copy(), stat, bootstrap=FAST)
        assert (d.estimate, d.difference.low, d.difference.high) == (0.0, 0.0, 0.0)
        assert d.verdict == "no measurable difference" and not d.measurable


def test_a_shift_of_five_on_every_seed_is_measured():
    rng = np.random.default_rng(2)
    a = rng.normal(40, 15, 20)                    # seeds vary a lot ...
    b = a + 5 + rng.normal(0, 1, 20)              # ... the paired shift hardly at all
    d = paired_difference(a, b, bootstrap=FAST, name_a="expert", name_b="PilotNet", unit="s")
    assert d.estimate == pytest.approx(5, abs=0.5)
    assert d.measurable and not d.difference.covers(0) and d.difference.low > 3
    assert d.verdict.startswith("PilotNet is higher than expert by 5.") and " s [" in d.verdict
    lower = paired_difference(b, a, bootstrap=FAST)
    assert lower.verdict.startswith("B is lower than A by") and lower.estimate == pytest.approx(-d.estimate)
    exact = paired_difference(a, a + 5.0, bootstrap=FAST)           # no noise: a zero-width interval
    assert exact.estimate == pytest.approx(5) and exact.difference.width == pytest.approx(0, abs=1e-9)


def test_unpaired_noise_is_no_measurable_difference():
    rng = np.random.default_rng(5)
    a, noise = rng.normal(40, 15, 20), rng.normal(0, 1, 20)
    d = paired_difference(a, a + noise - noise.mean(), bootstrap=FAST)       # no shift on average
    assert abs(d.estimate) < 1e-9 and d.difference.covers(0) and d.verdict == "no measurable difference"


def test_one_seed_is_not_a_measured_difference():
    d = paired_difference([30.0], [41.0], unit="s")
    assert d.estimate == 11.0 and not d.measurable and d.verdict.startswith("one seed only")


def test_mismatched_lengths_are_refused():
    with pytest.raises(StatsError, match="same seeds"):
        paired_difference([1.0, 2.0, 3.0], [1.0, 2.0])


def test_compare_runs_pairs_by_seed():
    rng = np.random.default_rng(8)
    ttf = np.clip(rng.normal(35, 15, 12), 1, 60)
    a = run(ttf, failures=[2] * 12, level="curves")
    b = run(np.minimum(ttf + 8 + rng.normal(0, 1, 12), 60), failures=[1] * 12, level="curves")
    c = compare_runs(a, b, name_a="PilotNet", name_b="VGG-19", bootstrap=FAST)
    assert set(c.differences) == {"time_to_failure_s", "autonomy_percent"}
    assert c.differences["time_to_failure_s"].verdict.startswith("VGG-19 is higher than PilotNet by")
    assert c.differences["autonomy_percent"].estimate == pytest.approx(10.0)     # 1 failure less per 60 s
    assert c.autonomy["PilotNet"].estimate == pytest.approx(80.0)
    assert c.autonomy["VGG-19"].estimate == pytest.approx(90.0)
    assert c.level == "curves" and c.seeds == tuple(range(10_000, 10_012))
    assert "VGG-19 vs PilotNet on 12 seeds, level curves" in str(c)
    same = compare_runs(a, a, metric="time_to_failure_s", bootstrap=FAST)
    assert same.differences["time_to_failure_s"].verdict == "no measurable difference"


def test_compare_runs_refuses_other_seeds_order_or_level():
    a = run([10, 20, 30])
    with pytest.raises(StatsError, match="different seeds"):
        compare_runs(a, run([10, 20, 30], seeds=[0, 1, 2]))
    with pytest.raises(StatsError, match="different order"):
        compare_runs(a, run([10, 20, 30], seeds=[10_002, 10_001, 10_000]))
    with pytest.raises(StatsError, match="different seeds"):
        compare_runs(a, run([10, 20]))
    with pytest.raises(StatsError, match="different levels"):
        compare_runs(run([10, 20, 30], level="easy"), run([10, 20, 30], level="curves"))
    with pytest.raises(StatsError, match="per_episode"):
        compare_runs({"episodes": 0}, a)
    with pytest.raises(StatsError, match="more than once"):
        compare_runs(run([1, 2], seeds=[5, 5]), run([1, 2], seeds=[5, 5]))


def test_compare_runs_notes_differing_settings():
    a, b = run([10, 20, 30]), run([12, 22, 31])
    a["settings"], b["settings"] = {"duration": 60, "driver": "x"}, {"duration": 30, "driver": "x"}
    assert compare_runs(a, b, bootstrap=FAST).notes == ("settings differ between A and B: duration",)


def test_summarise_one_result_and_several_drivers():
    r = run([60, 60, 40, 25, 60, 51], failures=[0, 0, 1, 2, 0, 1])
    s = summarise(r, bootstrap=FAST)
    assert set(s) == {"mean_time_to_failure_s", "median_time_to_failure_s", "autonomy_percent"}
    assert s["mean_time_to_failure_s"].estimate == pytest.approx(np.mean([60, 60, 40, 25, 60, 51]))
    assert s["median_time_to_failure_s"].estimate == pytest.approx(55.5)
    assert s["autonomy_percent"].estimate == pytest.approx((1 - 4 * 6.0 / 360.0) * 100)
    assert all(isinstance(v, Interval) and v.n == 6 for v in s.values())
    many = summarise({"expert": run([60] * 4), "model": r}, bootstrap=FAST)
    assert many["expert"]["mean_time_to_failure_s"].width == 0.0 and many["model"] == s


def test_the_json_file_of_the_evaluate_command_is_accepted():
    a, b = run([10, 20, 30]), run([12, 22, 31])
    file_a = {"drivers": {"pilotnet": a}, "settings": {"seed": 10_000, "checkpoint": "a.pt"}}
    file_b = {"drivers": {"vgg19": b}, "settings": {"seed": 10_000, "checkpoint": "b.pt"}}
    c = compare_runs(file_a, file_b, bootstrap=FAST)
    assert c.differences["time_to_failure_s"].estimate == pytest.approx(5 / 3)
    assert c.notes == ("settings differ between A and B: checkpoint",)
    assert set(summarise(file_a, bootstrap=FAST)) == {"pilotnet"}
    with pytest.raises(StatsError, match="2 drivers"):
        compare_runs({"drivers": {"x": a, "y": b}}, a)
