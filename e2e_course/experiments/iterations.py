"""The paper's Fig. 9: collect -> train -> evaluate -> improve the data, round after round
(notebook 04; ``e2e-course pipeline --iterations K``).

Round 0 is the pipeline's run (its data and models). Each later round improves the data one
of two ways and retrains every model from scratch on everything collected so far (round 0's
validation frames stay the validation set of every round; every frame a round adds trains):

* ``mix`` (the paper's way): the dominant failure of the last round picks a new strategy mix
  (:func:`~e2e_course.evaluation.metrics.propose_mix`: more recovery frames when cars leave their lane,
  more braking when they hit someone), and the expert records more frames with it;
* ``dagger`` (Ross et al. 2011): each model drives, mixed with the expert at ``beta = 0.5^round``,
  and the expert labels every frame the model visits (:class:`~e2e_course.drive.drivers.dagger.DaggerDriver`).

Each round's data, checkpoints and metrics stay under ``out/iterations`` (a folder named after
the levels and models when they are not the default ones), so the run resumes; round 0's scores
are the pipeline's own evaluations (``out/eval``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..data.dataset import DatasetError, read_manifest
from ..drive.backends import make_backend
from ..drive.drivers.dagger import DaggerDriver, beta_schedule
from ..drive.drivers.expert import ExpertDriver
from ..drive.drivers.model import ModelDriver
from ..drive.loop import StopWhen, run_episode
from ..evaluation.benchmark import model_spec, run_suite
from ..evaluation.metrics import EvalConfig, propose_mix
from ..evaluation.stats import Bootstrap, summarise
from ..files import atomic_write_json, atomic_write_text
from ..learn.train import TrainConfig
from ..learn.train_one import train_one
from ..presets import DEFAULT_MIX, DEFAULT_VIEW, Preset, get_preset
from ..record.collect import collect
from ..record.config import CollectConfig
from ..record.recorder import DatasetRecorder
from ..report.figures import display_name, plot_iterations, pyplot
from ..sim.scenarios import DAGGER_SEED_BASE, MIX_SEED_BASE, level_names

WAYS = ("mix", "dagger")
DEFAULT_LEVELS, DEFAULT_MODELS = ("cruise", "traffic", "curves"), ("pilotnet", "efficientnet_lite0")


@dataclass(frozen=True)
class IterationConfig:
    """Fig. 9's rounds: ``rounds`` of each of ``ways``, scored on ``levels`` (notebook 04).

    ``preset`` sizes each round's recording, training and evaluation; ``seed`` is the training
    seed; ``workers`` evaluation processes run the suites."""

    rounds: int = 3
    ways: tuple = WAYS
    levels: str = ",".join(DEFAULT_LEVELS)
    preset: Preset | str | None = None
    seed: int = 0
    view: str = DEFAULT_VIEW
    workers: int = 1
    progress: bool = True

    @property
    def sizes(self) -> Preset:
        return get_preset(self.preset)

    def evaluation(self) -> EvalConfig:
        return EvalConfig.from_preset(self.sizes, levels=self.levels, view=self.view, workers=self.workers,
                                      progress=self.progress)


def pooled(suite: dict, driver: str) -> dict:
    """All of a driver's episodes over the suite's levels, as one evaluation result."""
    rows = [e for res in suite["levels"].values() for e in res["drivers"][driver]["per_episode"]]
    return {"per_episode": rows, "collisions": sum(e["collisions"] for e in rows),
            "lane_departures": sum(e["lane_departures"] for e in rows)}


def round_point(suite: dict, driver: str) -> dict:
    """Mean time to failure and autonomy, with 95 % intervals, over every episode of the round."""
    s = summarise(pooled(suite, driver), ROUND_BOOTSTRAP)
    return {"ttf": s["mean_time_to_failure_s"], "autonomy": s["autonomy_percent"]}


def dagger_rollouts(out, checkpoint, frames: int, beta: float, seed: int, preset, view: str, progress: bool):
    """Record ``frames`` frames of the model driving (expert with probability ``beta``), every frame
    labelled by the expert and tagged ``dagger``; resumes what ``out`` holds."""
    backend = make_backend("highway", scenario={"vehicles_count": preset.vehicles_count}, view=view)
    recorder = DatasetRecorder(out, backend.frame_shape, backend.name, backend.fps,
                               extra={"view": view, "driver": "dagger", "beta": beta, "model": str(checkpoint),
                                      "label_mode": "the expert labels every frame the model visits"})
    driver = DaggerDriver(ModelDriver(checkpoint), ExpertDriver(mix="100,0,0"), beta, seed)
    episode, next_seed = recorder.next_episode, seed + recorder.next_episode
    try:
        while recorder.frames_recorded < frames:
            enough = StopWhen(lambda: recorder.frames_recorded >= frames)
            run_episode(backend, driver, [recorder, enough], seed=next_seed, episode=episode,
                        duration=preset.episode_seconds, on_failure="reset")
            episode, next_seed = episode + 1, next_seed + 1
    finally:
        recorder.close()
        backend.close()
    return out


ROUND_BOOTSTRAP = Bootstrap()


def _evaluate(models: dict, out: Path, config: IterationConfig, log) -> dict:
    return run_suite({k: model_spec(c) for k, c in models.items()}, config.evaluation(), out, log)


def _train(data, kind, run_dir, config: IterationConfig, log) -> str:
    """Train on round 0's data (split and capped as the pipeline did, so every round validates on
    the same frames) plus every frame the rounds added (all of them train)."""
    train = TrainConfig.from_preset(config.sizes, model=kind, seed=config.seed, split_folders=1)
    return train_one(data, run_dir, train, config.progress, log)["checkpoint"]


def iterations_folder(out: Path, levels, models) -> Path:
    """``out/iterations`` for the default levels and models, a folder named after them otherwise,
    so runs of different scope never share (or overwrite) each other's rounds."""
    names, models = level_names(levels), sorted(models)
    if tuple(names) == DEFAULT_LEVELS and models == sorted(DEFAULT_MODELS):
        return out / "iterations"
    return out / f"iterations-{'+'.join(names)}-{'+'.join(models)}"


def _check_mix(data: Path, mix: dict) -> None:
    """A round's data must have been recorded with the mix this round asks for."""
    if (data / "manifest.json").is_file():
        recorded = read_manifest(data).get("settings", {}).get("mix")
        if recorded is not None and recorded != mix:
            raise DatasetError(f"{data}: was recorded with mix {recorded}, this round asks for {mix}; "
                               "remove the folder to record the round again")


def mix_round(root: Path, r: int, mix: dict, base_data, models: list, config: IterationConfig, log):
    """One round of the paper's way: collect with ``mix``, retrain every model on all data so far."""
    _check_mix(root / f"round-{r}" / "data", mix)
    frames = config.sizes.collect_frames // 2
    log(f"      mix round {r}: collect {frames} frames with mix {mix}")
    collect(root / f"round-{r}" / "data", CollectConfig.from_preset(
        config.sizes, frames=frames, seed=MIX_SEED_BASE * r, mix=mix, view=config.view, progress=config.progress))
    data = [base_data] + [root / f"round-{k}" / "data" for k in range(1, r + 1)]
    return {k: _train(data, k, root / f"round-{r}" / k, config, log) for k in models}


def dagger_round(root: Path, r: int, previous: dict, base_data, config: IterationConfig, log):
    """One DAgger round: each model's rollouts labelled by the expert, aggregated, retrained."""
    out = {}
    for kind, ckpt in previous.items():
        beta = beta_schedule(r)
        log(f"      dagger round {r}: {kind} drives (beta {beta:g}), the expert labels")
        dagger_rollouts(root / f"round-{r}" / f"{kind}-data", ckpt, config.sizes.collect_steps // 2, beta,
                        DAGGER_SEED_BASE + 1000 * (r - 1), config.sizes, config.view, config.progress)
        data = [base_data] + [root / f"round-{k}" / f"{kind}-data" for k in range(1, r + 1)]
        out[kind] = _train(data, kind, root / f"round-{r}" / kind, config, log)
    return out


def run_iterations(out, base_models: dict, config: IterationConfig = IterationConfig(), log=print) -> dict:
    """Fig. 9 for both ways: ``base_models`` (kind -> round-0 checkpoint, trained on ``out/data``)."""
    out, levels = Path(out), config.levels
    root, base = iterations_folder(out, levels, base_models), out / "data"
    root.mkdir(parents=True, exist_ok=True)
    log(f"      round 0: the pipeline's models on {levels}")
    suite0 = _evaluate(base_models, out, config, log)   # shares out/eval
    history = {(w, k): [round_point(suite0, k)] for w in config.ways for k in base_models}
    notes = []
    mix, models, suite = dict(DEFAULT_MIX), dict(base_models), suite0
    for r in range(1, config.rounds + 1) if "mix" in config.ways else ():
        failures = {"collisions": sum(pooled(suite, k)["collisions"] for k in models),
                    "lane_departures": sum(pooled(suite, k)["lane_departures"] for k in models)}
        mix, why = propose_mix(failures, mix)
        notes.append(f"mix round {r}: {why}")
        models = mix_round(root / "mix", r, mix, base, list(base_models), config, log)
        suite = _evaluate(models, root / "mix" / f"round-{r}", config, log)
        for k in models:
            history[("mix", k)].append(round_point(suite, k))
    models = dict(base_models)
    for r in range(1, config.rounds + 1) if "dagger" in config.ways else ():
        models = dagger_round(root / "dagger", r, models, base, config, log)
        suite = _evaluate(models, root / "dagger" / f"round-{r}", config, log)
        for k in models:
            history[("dagger", k)].append(round_point(suite, k))
    return write_fig9(root, history, notes, levels, config.sizes)


def write_fig9(root: Path, history: dict, notes: list, levels, preset) -> dict:
    """Fig. 9 over rounds as a PNG, a JSON of the intervals and a short Markdown page."""
    fig = plot_iterations(history, levels=",".join(level_names(levels)), episode_s=preset.eval_seconds)
    fig.savefig(root / "fig9.png", dpi=90)
    pyplot().close(fig)
    data = {f"{w}/{k}": [{m: p[m].to_dict() for m in p} for p in pts] for (w, k), pts in history.items()}
    atomic_write_json(root / "fig9.json", {"levels": levels, "preset": preset.name, "rounds": data, "notes": notes,
                                           "bootstrap": ROUND_BOOTSTRAP.to_dict()})
    lines = [f"# Fig. 9 over data iterations ({preset.name} preset; levels {levels})", "", "![fig9](fig9.png)", "",
             "| way | model | " + " | ".join(f"round {i}" for i in range(max(len(v) for v in history.values()))) + " |",
             "|---|---|" + "---|" * max(len(v) for v in history.values())]
    for (w, k), pts in history.items():
        lines.append(f"| {w} | {display_name(k)} | " + " | ".join(
            f"TTF {p['ttf']}, autonomy {p['autonomy']}" for p in pts) + " |")
    lines += ["", "Mean time to first failure and autonomy over every episode of the levels, 95 % intervals."]
    lines += [""] + [f"- {n}" for n in notes]
    atomic_write_text(root / "report.md", "\n".join(lines) + "\n")
    return json.loads((root / "fig9.json").read_text())
