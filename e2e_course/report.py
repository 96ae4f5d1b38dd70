"""Figures and the Markdown report of a pipeline run (notebook 04 shows the same figures)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

DRIVER_COLOURS = {"pilotnet": "tab:blue", "vgg19": "tab:orange", "expert": "tab:green", "constant": "tab:gray"}


def _plt():
    import matplotlib

    from .notebook import _in_notebook
    if matplotlib.get_backend().lower() != "agg" and not _in_notebook():
        matplotlib.use("Agg")        # a command-line run writes PNGs and never needs a screen
    import matplotlib.pyplot as plt
    return plt


def plot_loss_curves(histories: dict, ax=None):
    """Train/validation loss per epoch for each model side by side (the paper's Fig. 8)."""
    plt = _plt()
    if ax is None:
        fig, axes = plt.subplots(1, max(len(histories), 1), figsize=(5 * max(len(histories), 1), 3.2), squeeze=False)
        axes = axes[0]
    else:
        fig, axes = ax.figure, [ax] * len(histories)
    for a, (name, rows) in zip(axes, histories.items()):
        ep = [r["epoch"] for r in rows]
        a.plot(ep, [r["train_loss"] for r in rows], "o-", label="train", color=DRIVER_COLOURS.get(name))
        a.plot(ep, [r["val_loss"] for r in rows], "s--", label="validation", color="k")
        a.set(title=name, xlabel="epoch", ylabel="MSE (normalised)")
        a.legend()
    fig.tight_layout()
    return fig


def plot_time_to_failure(metrics: dict, ax=None, duration: float | None = None):
    """Per-episode time driven before the first failure, per driver (the paper's Fig. 9)."""
    plt = _plt()
    names = list(metrics)
    n_ep = max(len(m["per_episode"]) for m in metrics.values())
    if ax is None:
        fig, ax = plt.subplots(figsize=(max(6, 0.6 * n_ep * len(names)), 3.2))
    width = 0.8 / len(names)
    for k, name in enumerate(names):
        ttf = [e["time_to_failure_s"] for e in metrics[name]["per_episode"]]
        ax.bar(np.arange(len(ttf)) + k * width, ttf, width, label=f"{name} (median {np.median(ttf):.0f} s)",
               color=DRIVER_COLOURS.get(name))
    if duration:
        ax.axhline(duration, color="k", lw=0.8, ls=":", label="episode length")
    ax.set(xlabel="held-out episode", ylabel="time to first failure (s)",
           title="time driven without leaving the lane or hitting a vehicle")
    ax.set_xticks(np.arange(n_ep) + 0.4 - width / 2, [str(i) for i in range(n_ep)])
    ax.legend(fontsize=8)
    ax.figure.tight_layout()
    return ax.figure


def plot_traces(traces: dict, axes=None):
    """Lateral offset, steering and throttle over time for one episode of each driver."""
    plt = _plt()
    if axes is None:
        fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True)
    for name, t in traces.items():
        c = DRIVER_COLOURS.get(name)
        axes[0].plot(t["time"], t["lateral_offset"], label=name, color=c)
        axes[1].plot(t["time"], t["steering"], color=c)
        axes[2].plot(t["time"], t["throttle"], color=c)
        fails = t["time"][t["failure"] > 0]
        for x in fails:
            axes[0].axvline(x, color=c, alpha=0.4, lw=0.8)
    for y in (3.0, -3.0):
        axes[0].axhline(y, color="r", ls=":", lw=0.8)
    axes[0].set(ylabel="lateral offset (m)", title="closed-loop traces (red: completely out of the lane)")
    axes[1].set(ylabel="steering (-100..100)")
    axes[2].set(ylabel="throttle (-60..60)", xlabel="time (s)")
    axes[0].legend(fontsize=8, ncol=4)
    axes[0].figure.tight_layout()
    return axes[0].figure


def metrics_table(metrics: dict) -> str:
    """The comparison table as Markdown."""
    head = ("| driver | episodes | mean TTF (s) | median TTF (s) | autonomy % | collisions | lane departures "
            "| mean abs lateral (m) | mean speed (m/s) | loop FPS | latency p50 / p95 (ms) |")
    rows = [head, "|" + "---|" * 11]
    for name, m in metrics.items():
        rows.append(f"| {name} | {m['episodes']} | {m['mean_time_to_failure_s']:.1f} | {m['median_time_to_failure_s']:.1f} "
                    f"| {m['autonomy_percent']:.1f} | {m['collisions']} | {m['lane_departures']} "
                    f"| {m['mean_abs_lateral_offset_m']:.2f} | {m['mean_speed_mps']:.1f} | {m['fps']:.0f} "
                    f"| {m['model_latency_ms_p50']:.2f} / {m['model_latency_ms_p95']:.2f} |")
    return "\n".join(rows)


def write_report(out: Path, info: dict, histories: dict, metrics: dict, traces: dict, notes: list[str]) -> Path:
    """``out/report.md`` with figures as PNG beside it."""
    from .files import atomic_write_bytes
    plt = _plt()
    out = Path(out)
    figs = {}
    if histories:
        figs["loss_curves.png"] = plot_loss_curves(histories)
    if metrics:
        figs["time_to_failure.png"] = plot_time_to_failure(metrics, duration=info.get("eval_seconds"))
    if traces:
        figs["traces.png"] = plot_traces(traces)
    for name, fig in figs.items():
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
    lines = [f"# e2e_course pipeline report ({info['preset']} preset)", "",
             f"Dataset: {info['frames']} frames in {info['episodes']} expert episodes ({info['data']}). "
             f"Evaluation: {info['eval_episodes']} held-out episodes of {info['eval_seconds']:g} s "
             f"(seeds from {info['eval_seed']}), steering gain {info['gain']}, throttle cap {info['cap']:.0%}.", ""]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    if histories:
        lines += ["## Training (paper Fig. 8)", "", "![loss curves](loss_curves.png)", "",
                  "| model | best epoch | val loss | val RMSE steering (/100) | val RMSE throttle (/60) | trainable | frozen | train time (s) |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, t in info["training"].items():
            lines.append(f"| {name} | {t['best_epoch']} | {t['best_val_loss']:.4f} | {t['rmse_steering']:.1f} "
                         f"| {t['rmse_throttle']:.1f} | {t['trainable']:,} | {t['frozen']:,} | {t['seconds']:.0f} |")
        lines.append("")
    if metrics:
        lines += ["## Closed loop (paper Fig. 9)", "", "![time to failure](time_to_failure.png)", "",
                  metrics_table(metrics), "", "TTF: time to the first failure (going completely out of the lane "
                  "or hitting a vehicle). Autonomy: (1 - failures x 6 s / elapsed) x 100, with the car put back "
                  "on its lane centre after each failure.", ""]
    if traces:
        lines += ["## Traces of the first episode", "", "![traces](traces.png)", ""]
    path = out / "report.md"
    atomic_write_bytes(path, lambda f: f.write("\n".join(lines).encode()))
    return path
