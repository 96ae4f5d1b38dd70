"""The course's figures, one helper each, shared by the notebooks and the pipeline's report.

Loss curves (the paper's Fig. 8), time to failure and autonomy per benchmark level with 95 %
intervals, closed-loop traces with the real failure thresholds, Fig. 9 over data
iterations, the steering-bias diagnostic and learning curves. Models are named the way tables
name them: "VGG-19 (random filters)" when its backbone had no ImageNet weights.
"""
from __future__ import annotations

import numpy as np

from ..evaluation.stats import bootstrap_interval, intervals_of
from ..learn.models import DISPLAY_NAMES
from ..plotting import pyplot

COLOURS = {"pilotnet": "tab:blue", "efficientnet_lite0": "tab:purple", "vgg19": "tab:orange",
           "expert": "tab:green", "constant": "tab:gray", "dagger": "tab:red", "mix": "tab:brown"}


def display_name(name: str, pretrained: bool | None = True) -> str:
    """"PilotNet", "EfficientNet-Lite0", "VGG-19 (random filters)", "expert", ..."""
    base = DISPLAY_NAMES.get(name, name)
    return base + (" (random filters)" if pretrained is False else "")


def plot_loss_curves(histories: dict, baseline: float | None = None, labels: dict | None = None, axes=None):
    """Training and validation loss per epoch, every model on the same axes (the paper's Fig. 8).
    ``histories``: name -> history rows; ``baseline``: the "predict the mean" validation loss.
    Each model's best validation epoch is ringed; the legend sits outside the axes."""
    plt = pyplot()
    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(11, 3.4), sharey=True)
    labels = labels or {}
    for name, rows in histories.items():
        ep = [r["epoch"] for r in rows]
        label, colour = labels.get(name, display_name(name)), COLOURS.get(name)
        axes[0].plot(ep, [r["train_loss"] for r in rows], "o-", color=colour, label=label)
        axes[1].plot(ep, [r["val_loss"] for r in rows], "s-", color=colour, label=label)
        if rows:
            best = min(rows, key=lambda r: r["val_loss"])
            axes[1].plot(best["epoch"], best["val_loss"], "o", ms=12, mfc="none", color=colour)
    from matplotlib.ticker import MaxNLocator
    epochs = sorted({r["epoch"] for rows in histories.values() for r in rows})
    for ax, title in zip(axes, ("training loss", "validation loss (ringed: the best epoch)")):
        if baseline is not None:
            ax.axhline(baseline, color="k", ls=":", lw=1, label="predict the mean")
        ax.set(title=title, xlabel="epoch", ylabel="MSE of [steering/100, throttle/60] (unitless)")
        ax.yaxis.set_tick_params(labelleft=True)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, nbins=min(max(len(epochs), 1), 10)))
        if len(epochs) == 1:
            ax.set_xticks(epochs)
    axes[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1))
    axes[0].figure.tight_layout()
    return axes[0].figure


def plot_loss_vs_time(histories: dict, feature_seconds: dict | None = None, labels: dict | None = None, ax=None,
                      baseline: float | None = None):
    """Validation loss against wall-clock seconds, a transfer model's feature pass included
    (its curve starts where the pass ends); ``baseline``: the "predict the mean" line."""
    plt = pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(7.5, 3.4))
    labels, feature_seconds = labels or {}, feature_seconds or {}
    for name, rows in histories.items():
        t = feature_seconds.get(name, 0.0) + np.cumsum([r["train_seconds"] + r["val_seconds"] for r in rows])
        ax.plot(t, [r["val_loss"] for r in rows], "o-", color=COLOURS.get(name), label=labels.get(name, display_name(name)))
    if baseline is not None:
        ax.axhline(baseline, color="k", ls=":", lw=1, label="predict the mean")
    ax.set(title="validation loss against time", xlabel="wall-clock seconds (transfer: after its feature pass)",
           ylabel="validation MSE (unitless)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1))
    ax.figure.tight_layout()
    return ax.figure


def failures_per_hour(metrics: dict, name: str = "result"):
    """Failures per simulated hour of one driver on one level, with its 95 % bootstrap interval over
    episodes (the mean of each episode's rate: the pooled rate, as every episode lasts the same).
    Autonomy is ``100 - rate / 6``: 98 % is 12 failures an hour, 100 % none."""
    rows = metrics["per_episode"]
    rates = [3600.0 * r["failures"] / r["duration_s"] if r["duration_s"] > 0 else 0.0 for r in rows]
    return bootstrap_interval(rates, "mean", unit="/h")


def _bars(ax, levels: list, k: int, width: float, ivs: list, style: dict) -> None:
    est = np.array([i.estimate for i in ivs])
    err = np.array([[i.estimate - i.low for i in ivs], [i.high - i.estimate for i in ivs]]).clip(min=0)
    ax.bar(np.arange(len(levels)) + k * width, est, width, yerr=err, capsize=2, **style)


def plot_suite(suite: dict, labels: dict | None = None, axes=None):
    """Median time to failure and failures per simulated hour per level and driver, with the 95 %
    bootstrap intervals the results state (notebook 04, the pipeline's report). Failures per hour,
    on a symmetric-log axis, keep apart what an autonomy axis of 0-100 % squeezes together:
    98 % autonomy is 12 failures an hour, 100 % none, 0 % 600 or more."""
    plt = pyplot()
    levels = list(suite["levels"])
    drivers = list(next(iter(suite["levels"].values()))["drivers"])
    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(max(9.5, 1.5 * len(levels) * 2 + 2), 3.8), layout="constrained")
    width, labels = 0.8 / max(len(drivers), 1), labels or {}
    for k, name in enumerate(drivers):
        style = dict(color=COLOURS.get(name), label=labels.get(name, display_name(name)))
        runs = [suite["levels"][lv]["drivers"][name] for lv in levels]
        _bars(axes[0], levels, k, width,
              [intervals_of(m, f"{lv}/{name}")["median_time_to_failure_s"] for lv, m in zip(levels, runs)], style)
        _bars(axes[1], levels, k, width, [failures_per_hour(m, f"{lv}/{name}") for lv, m in zip(levels, runs)], style)
    duration = next(iter(suite["levels"].values()))["settings"]["duration_s"]
    axes[0].axhline(duration, color="k", lw=0.8, ls=":")
    axes[0].set(title=f"median time to first failure (dotted: the {duration:g} s episode)",
                ylabel="time to first failure (s)")
    axes[1].set_yscale("symlog", linthresh=10)
    axes[1].set_ylim(bottom=0)
    axes[1].set(title="failures per simulated hour (autonomy = 100 - rate / 6)",
                ylabel="failures per hour (symlog)")
    for ax in axes:
        ax.set_xticks(np.arange(len(levels)) + 0.4 - width / 2, levels)
        ax.set_xlabel("benchmark level (bars: 95 % intervals)")
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=8)
    return axes[0].figure


def lane_limits(lane: int, lanes: int, width: float, car_width: float = 2.0) -> tuple[float, float]:
    """(left, right) lateral offsets where the failure rule fires in ``lane``: the whole car past a
    marking, ``(width + car) / 2``, or its centre off the road, ``width / 2``, in the outer lanes."""
    inner = (width + car_width) / 2
    return (-width / 2 if lane == 0 else -inner), (width / 2 if lane == lanes - 1 else inner)


def plot_traces(traces: dict, lanes: int = 4, width: float = 4.0, labels: dict | None = None, axes=None):
    """Lateral offset, steering and throttle over time for one episode of each driver, with the
    failure thresholds of the lane each driver was in (red dotted)."""
    plt = pyplot()
    if axes is None:
        fig, axes = plt.subplots(3, 1, figsize=(10, 6), sharex=True, layout="constrained")
    labels = labels or {}
    for name, t in traces.items():
        c = COLOURS.get(name)
        axes[0].plot(t["time"], t["lateral_offset"], label=labels.get(name, display_name(name)), color=c)
        axes[1].plot(t["time"], t["steering"], color=c)
        axes[2].plot(t["time"], t["throttle"], color=c)
        for x in np.asarray(t["time"])[np.asarray(t["failure"]) > 0]:
            axes[0].axvline(x, color=c, alpha=0.4, lw=0.8)
    lanes_seen = sorted({int(v) for t in traces.values() for v in np.asarray(t.get("lane", [1]))[:1]})
    for lane in lanes_seen:
        for y in lane_limits(lane, lanes, width):
            axes[0].axhline(y, color="r", ls=":", lw=0.8)
    axes[0].set(ylabel="lateral offset (m)",
                title=f"closed-loop traces (red: the failure rule in lane {', '.join(map(str, lanes_seen))})")
    axes[1].set(ylabel="steering (-100..100)")
    axes[2].set(ylabel="throttle (-60..60)", xlabel="time (s)")
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1))
    return axes[0].figure


def plot_iterations(rounds: dict, axes=None, levels: str = "", episode_s: float | None = None):
    """The paper's Fig. 9 over data iterations: for each way (mix re-tuning, DAgger) and model, mean
    time to failure and autonomy per round with 95 % intervals, the episodes of every level in
    ``levels`` pooled (notebook 04). ``rounds``: (way, model) -> list of per-round ``{"ttf": Interval,
    "autonomy": Interval}``; ``episode_s``: the episode length, which caps the time to failure."""
    plt = pyplot()
    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), layout="constrained")
    for (way, model), series in rounds.items():
        x = np.arange(len(series))
        style = "-" if way == "mix" else "--"
        for ax, key in zip(axes, ("ttf", "autonomy")):
            est = np.array([r[key].estimate for r in series])
            lo, hi = np.array([r[key].low for r in series]), np.array([r[key].high for r in series])
            ax.plot(x, est, "o" + style, color=COLOURS.get(model), label=f"{display_name(model)}, {way}")
            ax.fill_between(x, lo, hi, color=COLOURS.get(model), alpha=0.12)
    cap = f" (at most the {episode_s:g} s episode)" if episode_s else ""
    if episode_s:
        axes[0].axhline(episode_s, color="k", lw=0.8, ls=":")
    axes[0].set(title="mean time to first failure" + cap, xlabel="round", ylabel="time to first failure (s)")
    # autonomy from the lowest interval's decade up: a 0-100 axis would flatten the 97-vs-100 rounds
    low = min(r["autonomy"].low for series in rounds.values() for r in series)
    axes[1].set(title="autonomy", xlabel="round", ylabel="autonomy (%)",
                ylim=(max(0.0, 10 * np.floor(low / 10 - 0.2)), 101))
    for ax in axes:
        ax.set_xticks(range(max(len(s) for s in rounds.values())))
    if levels:
        axes[0].figure.suptitle(f"Fig. 9 over data iterations: episodes of {', '.join(str(levels).split(','))} "
                                "pooled per round; 95 % intervals", fontsize=10)
    axes[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1))
    return axes[0].figure


def plot_iterations_by_level(per_level: dict, episode_s: float | None = None):
    """Fig. 9 level by level: a row per level (mean time to failure, autonomy), a line per way and
    model with its 95 % interval band (notebook 04). ``per_level``: (way, model) -> {level: list of
    per-round ``{"ttf": Interval, "autonomy": Interval}``}."""
    plt = pyplot()
    levels = list(dict.fromkeys(lv for series in per_level.values() for lv in series))
    fig, axes = plt.subplots(len(levels), 2, figsize=(12, 2.6 * len(levels) + 0.6), squeeze=False,
                             layout="constrained")
    for i, (row, level) in enumerate(zip(axes, levels)):
        plot_iterations({key: series[level] for key, series in per_level.items() if level in series}, row,
                        episode_s=episode_s)
        for ax in row:
            ax.set_title(f"{level}: {ax.get_title()}", fontsize=9)
        if i > 0:                       # one legend, beside the first row
            row[-1].get_legend().remove()
    fig.suptitle("Fig. 9 over data iterations, level by level; 95 % intervals over episodes", fontsize=10)
    return fig


def plot_steering_bias(diagnostics: dict, labels: dict | None = None, axes=None):
    """Predicted against labelled steering on held-out frames, and the means on straight stretches."""
    plt = pyplot()
    if axes is None:
        fig, axes = plt.subplots(1, len(diagnostics), figsize=(4.8 * len(diagnostics), 3.4), squeeze=False,
                                 layout="constrained")
        axes = axes[0]
    bins = np.linspace(-60, 60, 41)
    for ax, (name, d) in zip(axes, diagnostics.items()):
        ax.hist(d["label_steering"], bins, histtype="step", color="k", lw=1.5, label="label (expert)")
        ax.hist(d["predicted_steering"], bins, histtype="step", color=COLOURS.get(name), lw=1.5, label="predicted")
        name_ = (labels or {}).get(name, display_name(name))
        if d["straight_frames"]:
            ax.axvline(d["straight_label_mean"], color="k", ls=":", lw=1)
            ax.axvline(d["straight_predicted_mean"], color=COLOURS.get(name), ls=":", lw=1)
            title = f"{name_}: straight {d['straight_predicted_mean']:+.1f} vs {d['straight_label_mean']:+.1f}"
        else:          # no straight stretch among these frames: the means over all of them
            title = (f"{name_}: all frames {np.mean(d['predicted_steering']):+.1f} "
                     f"vs {np.mean(d['label_steering']):+.1f} (no straight stretch)")
        ax.set(title=title, xlabel="steering (paper units, -100..100)", ylabel="validation frames")
        ax.legend(fontsize=7, loc="upper left")
    return axes[0].figure


def plot_learning_curve(curve: dict, ax=None, labels: dict | None = None, baseline: float | None = None):
    """Validation loss against the number of training frames, one line per model (``curve``:
    name -> [(frames, val_loss, ...), ...], what :func:`~e2e_course.learn.learning_curve.learning_curve`
    returns), on a log axis ticked at the sizes trained; ``baseline``: the "predict the mean" line."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator
    plt = pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(7.5, 3.4))
    sizes = sorted({int(p[0]) for points in curve.values() for p in points})
    for name, points in curve.items():
        n, loss = [p[0] for p in points], [p[1] for p in points]
        ax.plot(n, loss, "o-", color=COLOURS.get(name), label=(labels or {}).get(name, display_name(name)))
    if baseline is not None:
        ax.axhline(baseline, color="k", ls=":", lw=1, label="predict the mean")
    ax.set(xscale="log", xlabel="training frames (log scale)", ylabel="best validation MSE (unitless)",
           title="learning curve")
    ax.xaxis.set_major_locator(FixedLocator(sizes))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}"))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1))
    ax.figure.tight_layout()
    return ax.figure
