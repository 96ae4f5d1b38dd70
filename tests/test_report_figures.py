"""The benchmark and Fig. 9 figures (e2e_course.report.figures): axes labelled, legends off the data."""
import numpy as np
import pytest

from e2e_course.evaluation.stats import Interval, with_intervals
from e2e_course.report.figures import failures_per_hour, plot_iterations, plot_iterations_by_level, plot_suite


def result(failures, seconds=90.0):
    rows = [{"seed": 10_000 + i, "time_to_failure_s": seconds if f == 0 else 10.0, "failed": f > 0,
             "duration_s": seconds, "failures": f, "collisions": 0, "lane_departures": f}
            for i, f in enumerate(failures)]
    return with_intervals({"per_episode": rows, "collisions": 0, "lane_departures": sum(failures)})


def test_failures_per_hour_is_the_pooled_rate_and_matches_autonomy():
    r = result([0, 1, 0, 0, 1])                           # 2 failures in 450 s
    rate = failures_per_hour(r)
    assert rate.estimate == pytest.approx(2 * 3600 / 450) and rate.low <= rate.estimate <= rate.high
    autonomy = r["intervals"]["autonomy_percent"]["estimate"]
    assert autonomy == pytest.approx(100 - rate.estimate / 6)      # autonomy = 100 - rate / 6


def test_benchmark_figure_labels_axes_and_keeps_the_legend_outside():
    suite = {"levels": {lv: {"settings": {"duration_s": 90.0},
                             "drivers": {"pilotnet": result([0, 1, 0]), "expert": result([0, 0, 0]),
                                         "constant": result([12, 14, 13])}} for lv in ("cruise", "curves")}}
    fig = plot_suite(suite)
    ttf, rate = fig.axes
    assert "time to first failure (s)" == ttf.get_ylabel() and "failures per hour" in rate.get_ylabel()
    assert rate.get_yscale() == "symlog"
    heights = [p.get_height() for p in rate.patches]
    assert 0 in heights and any(h > 400 for h in heights)      # 100 % and a driver failing every few seconds
    legend = rate.get_legend()
    fig.canvas.draw()
    box, axes_box = legend.get_window_extent(), rate.get_window_extent()
    assert box.x0 >= axes_box.x1 - 1                         # beside the axes, not over the bars


def test_fig9_states_its_pooled_levels_and_episode_cap():
    iv = Interval(50.0, 40.0, 60.0, 0.95, 6, "s")
    rounds = {("mix", "pilotnet"): [{"ttf": iv, "autonomy": iv}] * 2}
    fig = plot_iterations(rounds, levels="cruise,traffic", episode_s=30)
    assert "cruise, traffic" in fig._suptitle.get_text() and "pooled" in fig._suptitle.get_text()
    assert "30 s episode" in fig.axes[0].get_title() and fig.axes[0].get_ylabel() and fig.axes[1].get_ylabel()
    assert any(np.allclose(line.get_ydata(), 30) for line in fig.axes[0].lines)     # the cap, drawn


def test_fig9_level_by_level_draws_a_row_per_level_with_interval_bands():
    iv, low = Interval(50.0, 40.0, 60.0, 0.95, 6, "s"), Interval(20.0, 10.0, 30.0, 0.95, 6, "s")
    per_level = {("mix", "pilotnet"): {"cruise": [{"ttf": iv, "autonomy": iv}] * 2,
                                       "traffic": [{"ttf": low, "autonomy": low}, {"ttf": iv, "autonomy": iv}]},
                 ("dagger", "pilotnet"): {"cruise": [{"ttf": iv, "autonomy": iv}] * 2,
                                          "traffic": [{"ttf": low, "autonomy": low}] * 2}}
    fig = plot_iterations_by_level(per_level, episode_s=90)
    assert len(fig.axes) == 4 and fig.axes[2].get_title().startswith("traffic: mean time to first failure")
    assert list(fig.axes[2].lines[0].get_ydata()) == [20.0, 50.0]             # the traffic row's mix line
    assert len(fig.axes[2].collections) == 2 and "level by level" in fig._suptitle.get_text()
    assert fig.axes[1].get_legend() is not None and fig.axes[3].get_legend() is None
    # each row's autonomy axis starts at the decade below its lowest interval, not at 0
    assert fig.axes[1].get_ylim() == (30.0, 101) and fig.axes[3].get_ylim() == (0.0, 101)


def test_fig9_autonomy_axis_shows_rounds_near_100():
    high = Interval(98.0, 96.0, 100.0, 0.95, 10, "%")
    fig = plot_iterations({("mix", "pilotnet"): [{"ttf": high, "autonomy": high}] * 3})
    assert fig.axes[1].get_ylim() == (90.0, 101)
