import numpy as np
import pytest

from e2e_course.data.balance import (
    NO_BALANCE,
    BalanceConfig,
    BalanceError,
    balance,
    side_by_side_histogram,
)


def constructed():
    """1000 frames: 100 right turns (+50), 50 left (-80), 100 braking, 750 straight forward."""
    c = np.zeros((1000, 2), np.float32)
    c[:, 1] = 30
    c[:100, 0], c[100:150, 0] = 50, -80
    c[150:250, 1] = -40
    strategies = np.array(["lane_center"] * 700 + ["recovery"] * 100 + ["braking"] * 200)
    return c, strategies


def test_paper_balancing_counts():
    c, st = constructed()
    idx, report = balance(c, st, BalanceConfig(drop_straight=0.5, turn_copies=2), seed=0)
    assert report.before == {"frames": 1000, "turn": 150, "straight_forward": 750, "braking": 100,
                             "per_strategy": {"braking": 200, "lane_center": 700, "recovery": 100}}
    # 375 straight dropped, 150 turns doubled
    assert len(idx) == 1000 - 375 + 150 == report.after["frames"]
    assert report.after["turn"] == 300 and report.after["straight_forward"] == 375
    assert report.after["braking"] == 100
    counts = np.bincount(idx, minlength=1000)
    assert (counts[:150] == 2).all() and counts[150:250].tolist() == [1] * 100
    assert np.all(np.diff(idx) >= 0)
    assert report.steps == [("drop 50% straight", 625), ("turns x2", 775)]


def test_deterministic_under_seed():
    c, st = constructed()
    a, _ = balance(c, st, seed=3)
    b, _ = balance(c, st, seed=3)
    d, _ = balance(c, st, seed=4)
    assert np.array_equal(a, b) and not np.array_equal(a, d)


def test_no_balance_is_identity_and_subset():
    c, st = constructed()
    idx, report = balance(c, st, NO_BALANCE)
    assert np.array_equal(idx, np.arange(1000)) and report.after == report.before
    sub = np.arange(500, 1000)
    idx, report = balance(c, st, BalanceConfig(), indices=sub)
    assert set(idx) <= set(sub) and report.before["frames"] == 500


def test_target_mix():
    c, st = constructed()
    mix = {"lane_center": 45, "recovery": 20, "braking": 35}
    idx, report = balance(c, st, BalanceConfig(drop_straight=0.0, turn_copies=1, target_mix=mix), seed=0)
    assert report.after["per_strategy"] == {"lane_center": 450, "recovery": 200, "braking": 350}
    # recovery was short (100 frames) and is repeated exactly twice
    assert (np.bincount(idx, minlength=1000)[700:800] == 2).all()
    # unnamed strategies are left alone
    _, report = balance(c, st, BalanceConfig(drop_straight=0.0, turn_copies=1,
                                             target_mix={"lane_center": 1, "recovery": 1}))
    assert report.after["per_strategy"] == {"lane_center": 400, "recovery": 400, "braking": 200}


def test_histogram_bins_cap():
    c, st = constructed()
    idx, report = balance(c, st, BalanceConfig(drop_straight=0.0, turn_copies=1, hist_bins=10))
    # bins holding frames: -0.8, 0.0, +0.5 -> cap ceil(1000 / 3) = 334
    assert report.after["frames"] == 50 + 334 + 100
    assert "cap 10 bins at 334" in report.steps[-1][0]


def test_report_text():
    c, st = constructed()
    _, report = balance(c, st)
    text = report.text()
    assert "before" in text and "strategy recovery" in text and "[-0.05,+0.05)" in text
    assert side_by_side_histogram({"x": np.zeros(5)}).count("\n") == 21


def test_errors():
    c, st = constructed()
    with pytest.raises(BalanceError, match="drop_straight"):
        BalanceConfig(drop_straight=1.5)
    with pytest.raises(BalanceError, match="unknown strategy"):
        BalanceConfig(target_mix={"swerving": 1})
    with pytest.raises(BalanceError, match="no such frames"):
        balance(c, st, BalanceConfig(target_mix={"human": 1}))
    straight = np.zeros((10, 2), np.float32)
    straight[:, 1] = 20
    with pytest.raises(BalanceError, match="no frames left.*drop_straight"):
        balance(straight, None, BalanceConfig(drop_straight=1.0))
    bad = c.copy()
    bad[7, 1] = np.nan
    with pytest.raises(BalanceError, match="frame 7"):
        balance(bad, st)
    with pytest.raises(BalanceError, match="empty"):
        balance(c, st, indices=[])
