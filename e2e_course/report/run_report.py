"""The Markdown report of a pipeline run, its figures as PNGs beside it (notebook 04 shows the same).

Every closed-loop number comes with its 95 % bootstrap interval over episodes, read from the
results the benchmark wrote, and differences between drivers are stated as measured or not
(:mod:`e2e_course.evaluation.stats`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..evaluation.stats import compare_runs, intervals_of
from ..files import atomic_write_text
from .figures import display_name, plot_loss_curves, plot_steering_bias, plot_suite, plot_traces, pyplot


def _fmt(iv, unit: str = "") -> str:
    return f"{iv.estimate:.1f}{unit} [{iv.low:.1f}, {iv.high:.1f}]"


def suite_table(suite: dict, labels: dict | None = None) -> str:
    """Per level and driver: median and mean time to failure and autonomy, each with its 95 % interval."""
    labels = labels or {}
    rows = ["| level | driver | median TTF (s) | mean TTF (s) | autonomy % | collisions | departures | failure kinds |",
            "|---|---|---|---|---|---|---|---|"]
    for level, res in suite["levels"].items():
        for name, m in res["drivers"].items():
            s = intervals_of(m, f"{level or 'evaluation'}/{name}")
            kinds = ", ".join(f"{k} {n}" for k, n in m.get("failure_kinds", {}).items()) or "-"
            rows.append(f"| {level} | {labels.get(name, display_name(name))} | {_fmt(s['median_time_to_failure_s'])} | "
                        f"{_fmt(s['mean_time_to_failure_s'])} | {_fmt(s['autonomy_percent'])} | {m['collisions']} | "
                        f"{m['lane_departures']} | {kinds} |")
    return "\n".join(rows)


def comparison_lines(suite: dict, a: str, b: str, labels: dict | None = None) -> list[str]:
    """One line per level: the paired difference of ``b`` over ``a`` (same seeds), measured or not."""
    labels = labels or {}
    lines = []
    for level, res in suite["levels"].items():
        if a in res["drivers"] and b in res["drivers"]:
            c = compare_runs(res["drivers"][a], res["drivers"][b], name_a=labels.get(a, display_name(a)),
                             name_b=labels.get(b, display_name(b)))
            lines.append(f"- {level}: autonomy: {c.differences['autonomy_percent'].verdict}; time to failure: "
                         f"{c.differences['time_to_failure_s'].verdict}")
    return lines


def training_table(training: dict, labels: dict) -> str:
    rows = ["| model | weights | best epoch | best val loss | val RMSE steering (/100) | val RMSE throttle (/60) | "
            "trainable | frozen | feature pass (s) | train time (s) | time to reach {target} (s) | augmentations |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    target = max(t["best_val_loss"] for t in training.values())
    rows[0] = rows[0].format(target=f"val loss {target:.4f}")
    for name, t in training.items():
        aug = t.get("augmentations") or {}
        seen = ", ".join(f"{k} {aug[k]:g}" for k in ("flip", "dark", "shift", "shadow") if aug.get(k)) or "none"
        rows.append(f"| {labels[name]} | {t.get('weights_label', '-')} | {t['best_epoch']} | {t['best_val_loss']:.4f} | "
                    f"{t['rmse_steering']:.1f} | {t['rmse_throttle']:.1f} | {t['trainable']:,} | {t['frozen']:,} | "
                    f"{t.get('feature_seconds', 0):.0f} | {t['seconds']:.0f} | {time_to_reach(t, target):.0f} | "
                    f"{seen} ({aug.get('how', '-')}) |")
    return "\n".join(rows)


def time_to_reach(t: dict, target: float) -> float:
    """Wall seconds until the validation loss first reached ``target`` (feature pass included)."""
    elapsed = t.get("feature_seconds", 0.0)
    for row in t.get("history", []):
        elapsed += row["train_seconds"] + row["val_seconds"]
        if row["val_loss"] <= target + 1e-12:
            return elapsed
    return math.nan


def _save(out: Path, name: str, fig) -> str:
    plt = pyplot()
    fig.savefig(out / name, dpi=90)
    plt.close(fig)
    return name


def write_report(out, info: dict, training: dict, suite: dict, diagnostics: dict, notes: list,
                 labels: dict) -> Path:
    """``out/report.md`` with its figures (PNG) beside it: ``training`` (kind -> what ``train_one``
    returned, its history included), the benchmark ``suite`` (its first cruise traces drawn)."""
    out = Path(out)
    histories = {k: t["history"] for k, t in training.items() if "history" in t}
    traces = first_traces(suite) if suite else {}
    lines = [f"# e2e_course pipeline report ({info['preset']} preset, {info['view']} view)", "",
             f"Dataset: {info['frames']} frames in {info['episodes']} expert episodes (`{info['data']}`). "
             f"Evaluation: {info['eval_episodes']} held-out episodes of {info['eval_seconds']:g} s per level, "
             f"steering gain {info['gain']}, throttle cap {info['cap']:.0%} (at most {info['cap'] * 60:g} of 60).", ""]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    if histories:
        fig = plot_loss_curves(histories, info.get("baseline_val_loss"), labels)
        lines += ["## Training (the paper's Fig. 8)", "", f"![loss curves]({_save(out, 'loss_curves.png', fig)})", "",
                  training_table(training, labels), "",
                  "The dotted line is the validation loss of always predicting the training mean.", ""]
    if suite:
        fig = plot_suite(suite, labels)
        lines += ["## Closed loop on the benchmark levels", "",
                  f"![benchmark]({_save(out, 'benchmark.png', fig)})", "", suite_table(suite, labels), "",
                  "TTF: time to the first failure (a collision, or the car completely out of its lane or off the "
                  "road). Autonomy: (1 - failures x 6 s / elapsed) x 100, the car put back on its lane centre "
                  "after each failure. Brackets: 95 % bootstrap intervals over episodes. Time to failure is the paper's "
                  "measure; its Fig. 9 follows it over data iterations (`--iterations`, notebook 04), not over levels.",
                  ""]
        models = [n for n in training if n in next(iter(suite["levels"].values()))["drivers"]]
        for a, b in zip(models, models[1:]):
            lines += [f"Paired on the same seeds, {labels[b]} against {labels[a]}:"] + \
                comparison_lines(suite, a, b, labels) + [""]
        lines += gallery_lines(suite, labels)
    if traces:
        fig = plot_traces(traces, info.get("lanes", 4), info.get("lane_width", 4.0), labels)
        lines += ["## Traces of the first cruise episode", "", f"![traces]({_save(out, 'traces.png', fig)})", ""]
    if diagnostics:
        fig = plot_steering_bias(diagnostics, labels)
        lines += ["## What the models predict on validation frames", "",
                  f"![steering bias]({_save(out, 'steering_bias.png', fig)})", ""] + [
            f"- {labels[n]}: on {d['straight_frames']} straight-stretch frames the expert steered "
            f"{d['straight_label_mean']:+.1f} on average and the model predicts {d['straight_predicted_mean']:+.1f}; "
            f"steering RMSE {d['steering_rmse']:.1f} (paper units)." for n, d in diagnostics.items()] + [""]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path


def gallery_lines(suite: dict, labels: dict, per_driver: int = 2) -> list[str]:
    """The first failures of each driver: the last 2 s before it, as saved by the benchmark."""
    lines = ["### The last 2 s before failures", ""]
    for level, res in suite["levels"].items():
        for name, m in res["drivers"].items():
            for g in m.get("gallery", [])[:per_driver]:
                lines.append(f"- {labels.get(name, display_name(name))}, {level}: {g['kind']} at {g['time']:.1f} s "
                             f"(seed {g['seed']})\n\n  ![{g['kind']}](gallery/{level}/{g['image']})")
    return lines + [""] if len(lines) > 2 else []


def metrics_table(metrics: dict, labels: dict | None = None) -> str:
    """One evaluation (driver -> metrics) as a Markdown table with 95 % intervals."""
    return suite_table({"levels": {"": {"drivers": metrics}}}, labels).replace("|  |", "| - |")


def first_traces(suite: dict, level: str = "cruise") -> dict:
    """driver -> the first episode's trace arrays on ``level`` (or the first level run)."""
    res = suite["levels"].get(level) or next(iter(suite["levels"].values()))
    return {n: {k: np.asarray(v, float) for k, v in m["first_trace"].items()} for n, m in res["drivers"].items()
            if "first_trace" in m}
