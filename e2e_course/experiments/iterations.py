"""The paper's Fig. 9: collect -> train -> evaluate -> improve the data, round after round
(notebook 04; ``e2e-course pipeline --iterations K``).

Round 0 is a first run, made the way a team starts: at a preset with ``first_run_frames`` (laptop,
paper) the expert records that many frames on the course alone with the default mix, and every
model trains on them in the iterations folder (the paper's first run had not yet seen its
failures; the pipeline's own run, on every condition, stays as it is). At the quick preset round 0
is the pipeline's run. Each later round improves the data one of two ways and retrains every model
on everything collected so far (round 0's validation frames stay the validation set of every
round; every frame a round adds trains). A later round starts from the previous round's weights and
trains half the preset's epochs (a warm start; ``warm_start=False``, ``--rounds-from-scratch``:
fresh weights and every epoch, in a folder of its own; ``bench/warm_start.py`` compares the two).
Each later round adds the preset's ``round_frames``, half a first run:

* ``mix`` (the paper's way): the last round's failures, level by level, choose the strategy mix
  and the collection conditions of the next (:mod:`~e2e_course.experiments.next_round`: rear-ends
  -> braking in dense traffic, departures on curves -> recovery on tight curves, ...), and the
  expert records that many frames with them;
* ``dagger`` (Ross et al. 2011): each model drives that many frames in several episodes on their own
  seeds in the conditions of the levels it failed on, mixed with the expert at ``beta = 0.5^round``,
  and the expert labels every frame it visits (:mod:`~e2e_course.experiments.dagger`, batched).

Each round's data, checkpoints and metrics stay under ``out/iterations`` (a folder named after the
levels and models when they are not the default ones, and "-from-scratch" without warm starts), so
the run resumes, and a finished run writes nothing when it runs again. ``fig9.json`` and
``report.md`` give each round per level and pooled, with 95 % intervals, the last round against
round 0 paired per level, and each round's notes.
"""
from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..data.dataset import read_manifest_if_any
from ..drive.drivers.dagger import beta_schedule
from ..drive.lockstep import check_count
from ..errors import CourseError
from ..evaluation.benchmark import model_spec, run_suite
from ..evaluation.metrics import EvalConfig
from ..evaluation.stats import Bootstrap, Interval, compare_runs, summarise
from ..files import atomic_write_bytes
from ..learn.train import TrainConfig
from ..learn.train_one import train_one
from ..presets import (COURSE_ONLY, DAGGER_MIN_ROLLOUTS, DEFAULT_MIX, DEFAULT_VIEW, MAX_ITERATIONS, Fig9Scope, Preset,
                       get_preset)
from ..record.collect import collect, frames_in
from ..record.config import CollectConfig
from ..report.figures import display_name, plot_iterations, plot_iterations_by_level, pyplot
from ..sim.scenarios import DAGGER_SEED_BASE, MIX_SEED_BASE, SIMULATION_HZ, LevelError, level_names
from .dagger import DaggerPlan, record_dagger
from .next_round import dagger_levels, failures_by_level, next_mix_round

WAYS = ("mix", "dagger")
DEFAULT_LEVELS, DEFAULT_MODELS = tuple(Fig9Scope().levels.split(",")), Fig9Scope().models
ROUND_BOOTSTRAP = Bootstrap()


class IterationError(CourseError, ValueError):
    """A number of rounds, a way or a level that Fig. 9's iterations do not know."""


def check_ways(ways) -> tuple:
    """``ways`` ("mix,dagger" or a sequence) as a tuple, each one of :data:`WAYS`."""
    names = tuple(w.strip() for w in ways.split(",") if w.strip()) if isinstance(ways, str) else tuple(ways)
    bad = [w for w in names if w not in WAYS]
    if bad or not names:
        raise IterationError(f"--ways: unknown way {bad[0] if bad else ways!r}; expected some of {', '.join(WAYS)}")
    return names


def check_levels(levels) -> str:
    """``levels`` checked (a suite name or a comma list of levels), as given."""
    try:
        level_names(levels)
    except LevelError as exc:
        raise IterationError(f"--iteration-levels: {exc}") from None
    return levels if isinstance(levels, str) else ",".join(levels)


@dataclass(frozen=True)
class IterationConfig:
    """Fig. 9's rounds: ``rounds`` of each of ``ways``, scored on ``levels`` (notebook 04).

    ``preset`` sizes each round's recording, training and evaluation (and round 0, its
    ``first_run_frames``); ``seed`` is the training seed; ``workers`` evaluation processes run the
    suites; ``batch``: DAgger episodes driven side by side (None: chosen from the model's cost);
    ``warm_start``: a later round starts from the previous round's weights with half the epochs."""

    rounds: int = 3
    ways: tuple = WAYS
    levels: str = ",".join(DEFAULT_LEVELS)
    preset: Preset | str | None = None
    seed: int = 0
    view: str = DEFAULT_VIEW
    workers: int = 1
    progress: bool = True
    batch: int | None = None
    warm_start: bool = True

    def __post_init__(self):
        if isinstance(self.rounds, bool) or not isinstance(self.rounds, int) or not 0 <= self.rounds <= MAX_ITERATIONS:
            raise IterationError(f"--iterations must be a whole number from 0 to {MAX_ITERATIONS}, got {self.rounds!r}")
        object.__setattr__(self, "ways", check_ways(self.ways))
        object.__setattr__(self, "levels", check_levels(self.levels))
        check_count(self.batch, "batch")

    @property
    def sizes(self) -> Preset:
        return get_preset(self.preset)

    def evaluation(self) -> EvalConfig:
        return EvalConfig.from_preset(self.sizes, levels=self.levels, view=self.view, workers=self.workers,
                                      progress=self.progress)


def round_point(suite: dict, driver: str, level: str | None = None) -> dict:
    """Mean time to failure and autonomy, with 95 % intervals, over the round's episodes on
    ``level`` (None: every level of the suite, pooled)."""
    levels = [level] if level else list(suite["levels"])
    rows = [e for name in levels for e in suite["levels"][name]["drivers"][driver]["per_episode"]]
    s = summarise({"per_episode": rows}, ROUND_BOOTSTRAP)
    return {"ttf": s["mean_time_to_failure_s"], "autonomy": s["autonomy_percent"]}


def _evaluate(models: dict, out: Path, config: IterationConfig, log) -> dict:
    return run_suite({k: model_spec(c) for k, c in models.items()}, config.evaluation(), out, log)


def _train(data: list, kind, run_dir, config: IterationConfig, log, previous: str | None = None) -> str:
    """Train on round 0's data (split and capped as round 0 was, so every round validates on the
    same frames) plus every frame the rounds added (all of them train); with ``previous`` (the last
    round's checkpoint) and ``config.warm_start``, from its weights for half the preset's epochs."""
    warm = dict(init=str(previous), epochs=max(1, config.sizes.epochs // 2)) if previous and config.warm_start else {}
    train = TrainConfig.from_preset(config.sizes, model=kind, seed=config.seed, split_folders=1, **warm)
    return train_one(data, run_dir, train, config.progress, log)["checkpoint"]


def iterations_folder(out: Path, levels, models, warm_start: bool = True) -> Path:
    """``out/iterations`` for the default levels and models, a folder named after them otherwise
    (and "-from-scratch" without warm starts), so runs of different scope never share (or
    overwrite) each other's rounds."""
    names, models = level_names(levels), sorted(models)
    scratch = "" if warm_start else "-from-scratch"
    if tuple(names) == DEFAULT_LEVELS and models == sorted(DEFAULT_MODELS):
        return out / f"iterations{scratch}"
    return out / f"iterations-{'+'.join(names)}-{'+'.join(models)}{scratch}"


def round_folder(out, root: Path, sizes: Preset, way: str, r: int) -> Path:
    """Where round ``r`` of ``way`` keeps its ``eval/``: round 0, shared by both ways, in the first
    run's folder (or, without ``first_run_frames``, the pipeline's run ``out``)."""
    if r:
        return root / way / f"round-{r}"
    return root / "round-0" if sizes.first_run_frames is not None else Path(out)


def round0_data(out, root: Path, sizes: Preset) -> Path:
    """The dataset round 0 trains on and later rounds add to: the first run's recording in
    ``root/round-0/data`` (or, without ``first_run_frames``, the pipeline's ``out/data``)."""
    return root / "round-0" / "data" if sizes.first_run_frames is not None else Path(out) / "data"


def round_data(root: Path, base: Path, way: str, r: int, kind: str | None = None) -> list:
    """The dataset folders round ``r`` of ``way`` trains on: round 0's ``base``, then what each round
    added (a mix round's expert frames; a DAgger round's, ``kind``'s own rollouts)."""
    added = "data" if way == "mix" else f"{kind}-data"
    return [Path(base)] + [root / way / f"round-{k}" / added for k in range(1, r + 1)]


def _collect_once(data: Path, config: CollectConfig) -> None:
    """Record ``config`` into ``data`` unless it holds its frames already (then nothing is touched)."""
    if frames_in(data) < config.frames:
        collect(data, config)


def first_run(out: Path, root: Path, base_models: dict, config: IterationConfig, log) -> tuple[dict, Path, dict]:
    """Round 0: (models, the data later rounds add to, its evaluation). With the preset's
    ``first_run_frames`` a first recording (the course only, the default mix) trained in
    ``root/round-0``; else the pipeline's models and data (``base_models``, ``out/data``, ``out/eval``)."""
    sizes = config.sizes
    if sizes.first_run_frames is None:
        log(f"      round 0: the pipeline's models on {config.levels}")
        return dict(base_models), round0_data(out, root, sizes), _evaluate(base_models, out, config, log)
    data = round0_data(out, root, sizes)
    log(f"      round 0: a first run, {sizes.first_run_frames} frames on the course with the default mix")
    _collect_once(data, CollectConfig.from_preset(sizes, frames=sizes.first_run_frames, conditions=COURSE_ONLY,
                                                  mix=dict(DEFAULT_MIX), seed=config.seed, view=config.view,
                                                  progress=config.progress))
    models = {k: _train([data], k, root / "round-0" / k, config, log) for k in base_models}
    return models, data, _evaluate(models, root / "round-0", config, log)


def round0_note(config: IterationConfig) -> str:
    sizes = config.sizes
    if sizes.first_run_frames is None:
        return "round 0: the pipeline's run (its data and models)"
    return (f"round 0: a first run, {sizes.first_run_frames} frames recorded on the course alone with the "
            f"default mix {DEFAULT_MIX}, before any failure was seen (the pipeline's own recording: "
            f"{sizes.collect_frames} frames on {', '.join(sizes.collect_conditions)})")


def _check_round(data: Path, mix: dict, conditions: tuple) -> None:
    """A round's data must have been recorded with the mix and conditions this round asks for."""
    manifest = read_manifest_if_any(data)
    if manifest is None:
        return
    recorded_mix = manifest.get("settings", {}).get("mix")
    recorded = [e.get("condition") for e in manifest["episodes"]]
    if recorded_mix not in (None, mix) or recorded != [conditions[i % len(conditions)] for i in range(len(recorded))]:
        raise IterationError(f"{data}: was recorded with mix {recorded_mix} in conditions "
                             f"{', '.join(map(str, dict.fromkeys(recorded)))}, this round asks for {mix} in "
                             f"{', '.join(conditions)}; remove the folder to record the round again")


def mix_round(root: Path, r: int, choice, base_data, models: dict, config: IterationConfig, log) -> dict:
    """One round of the paper's way: collect with ``choice`` (its mix and conditions), retrain
    every model (kind -> the last round's checkpoint) on all data so far."""
    data = root / f"round-{r}" / "data"
    _check_round(data, choice.mix, choice.conditions)
    frames = config.sizes.round_frames
    log(f"      mix round {r}: collect {frames} frames with mix {choice.mix} in {', '.join(choice.conditions)}")
    _collect_once(data, CollectConfig.from_preset(
        config.sizes, frames=frames, seed=MIX_SEED_BASE * r, mix=choice.mix, conditions=choice.conditions,
        view=config.view, progress=config.progress))
    every = round_data(root.parent, base_data, "mix", r)
    return {k: _train(every, k, root / f"round-{r}" / k, config, log, last) for k, last in models.items()}


def run_mix(root: Path, round0: tuple, config: IterationConfig, notes: list, log) -> list:
    """Every mix round after ``round0`` (models, data, suite); returns each round's suite, round 0's first."""
    models, base, suite = round0
    mix, suites = dict(DEFAULT_MIX), [suite]
    for r in range(1, config.rounds + 1):
        choice = next_mix_round(failures_by_level(suites[-1], models), mix, COURSE_ONLY)
        notes.append(f"mix round {r}: from round {r - 1}'s failures, {choice.why}; mix {choice.mix}")
        models = mix_round(root / "mix", r, choice, base, models, config, log)
        suites.append(_evaluate(models, root / "mix" / f"round-{r}", config, log))
        mix = choice.mix
    return suites


def dagger_plan(checkpoint: str, failures: dict, r: int, config: IterationConfig) -> DaggerPlan:
    """Round ``r``'s rollouts for one model: the preset's ``round_frames``, in at least
    ``DAGGER_MIN_ROLLOUTS`` episodes of the preset's episode length at most, on the levels it failed on."""
    sizes = config.sizes
    frames = sizes.round_frames
    rollouts = max(DAGGER_MIN_ROLLOUTS, math.ceil(frames / (sizes.episode_seconds * SIMULATION_HZ)))
    return DaggerPlan(checkpoint, dagger_levels(failures, rollouts), frames / (rollouts * SIMULATION_HZ),
                      beta_schedule(r), DAGGER_SEED_BASE + 1000 * (r - 1), sizes.vehicles_count, config.view,
                      config.batch)


def run_dagger(root: Path, round0: tuple, config: IterationConfig, notes: list, log) -> list:
    """Every DAgger round after ``round0``; returns each round's suite, round 0's first."""
    models, base, suite = round0
    suites = [suite]
    for r in range(1, config.rounds + 1):
        trained = {}
        for kind, ckpt in models.items():
            plan = dagger_plan(ckpt, failures_by_level(suites[-1], [kind]), r, config)
            seeds = [s for level in plan.seeds().values() for s in level]
            notes.append(f"dagger round {r}, {display_name(kind)}: beta {plan.beta:g} ({plan.schedule}: the expert's "
                         f"controls run on that share of steps, the model's on the rest; the expert labels every "
                         f"frame); {len(seeds)} rollouts of {plan.seconds:g} s on seeds {seeds[0]}-{seeds[-1]}, "
                         f"per level {plan.levels} (where round {r - 1}'s model failed)")
            log(f"      dagger round {r}: {kind} drives (beta {plan.beta:g}) on {plan.levels}, the expert labels")
            record_dagger(root / "dagger" / f"round-{r}" / f"{kind}-data", plan)
            every = round_data(root, base, "dagger", r, kind)
            trained[kind] = _train(every, kind, root / "dagger" / f"round-{r}" / kind, config, log, ckpt)
        models = trained
        suites.append(_evaluate(models, root / "dagger" / f"round-{r}", config, log))
    return suites


def run_iterations(out, base_models: dict, config: IterationConfig = IterationConfig(), log=print) -> dict:
    """Fig. 9 for ``config.ways``: ``base_models`` (kind -> the pipeline's checkpoint, trained on
    ``out/data``) are round 0 at a preset without ``first_run_frames``; at one with it only their
    kinds are read and round 0 is a first run (:func:`first_run`)."""
    out = Path(out)
    root = iterations_folder(out, config.levels, base_models, config.warm_start)
    root.mkdir(parents=True, exist_ok=True)
    round0 = first_run(out, root, base_models, config, log)
    notes = [round0_note(config)]
    runners = {"mix": run_mix, "dagger": run_dagger}
    suites = {way: runners[way](root, round0, config, notes, log) for way in config.ways}
    return write_fig9(root, suites, list(base_models), notes, config)


# -- Fig. 9: the figure, its JSON and its page -------------------------------------------------------
def fig9_data(suites: dict, kinds: list, config: IterationConfig) -> dict:
    """Each way and model's rounds, pooled and per level, and the last round against round 0 paired
    on each level (time to failure and autonomy per episode, with intervals), as JSON."""
    levels = level_names(config.levels)
    pooled, per_level, paired = {}, {}, {}
    for way, rounds in suites.items():
        for k in kinds:
            key = f"{way}/{k}"
            pooled[key] = [_as_dict(round_point(s, k)) for s in rounds]
            per_level[key] = {lv: [_as_dict(round_point(s, k, lv)) for s in rounds] for lv in levels}
            if len(rounds) > 1:
                paired[key] = {lv: _paired(rounds[0], rounds[-1], lv, k, len(rounds) - 1) for lv in levels}
    sizes = config.sizes
    return {"levels": config.levels, "preset": sizes.name, "rounds": pooled, "per_level": per_level,
            "last_vs_round0": paired, "episodes_per_level": sizes.eval_episodes, "episode_seconds": sizes.eval_seconds,
            "bootstrap": ROUND_BOOTSTRAP.to_dict()}


def _as_dict(point: dict) -> dict:
    return {m: iv.to_dict() for m, iv in point.items()}


def _paired(first: dict, last: dict, level: str, kind: str, r: int) -> dict:
    a, b = (s["levels"][level]["drivers"][kind] for s in (first, last))
    c = compare_runs({**a, "level": level}, {**b, "level": level}, name_a="round 0", name_b=f"round {r}",
                     bootstrap=ROUND_BOOTSTRAP)
    return {"round": r, **{m: {"difference": d.difference.to_dict(), "verdict": d.verdict}
                           for m, d in (("ttf", c.differences["time_to_failure_s"]),
                                        ("autonomy", c.differences["autonomy_percent"]))}}


def write_if_changed(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically unless it already holds exactly that (a finished run
    that runs again leaves every file as it was)."""
    if not (path.is_file() and path.read_bytes() == data):
        atomic_write_bytes(path, lambda f: f.write(data))


def write_fig9(root: Path, suites: dict, kinds: list, notes: list, config: IterationConfig) -> dict:
    """Fig. 9 over rounds: ``fig9.png`` (pooled), ``fig9-levels.png`` (per level), ``fig9.json`` and
    ``report.md``; returns the JSON."""
    data = {**fig9_data(suites, kinds, config), "notes": notes}
    history = {tuple(key.split("/")): pts for key, pts in _intervals(data["rounds"]).items()}
    per_level = {tuple(key.split("/")): {lv: pts for lv, pts in _intervals(levels).items()}
                 for key, levels in data["per_level"].items()}
    for name, fig in (("fig9.png", plot_iterations(history, levels=data["levels"], episode_s=data["episode_seconds"])),
                      ("fig9-levels.png", plot_iterations_by_level(per_level, episode_s=data["episode_seconds"]))):
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=90, metadata={"Software": None})
        pyplot().close(fig)
        write_if_changed(root / name, buffer.getvalue())
    write_if_changed(root / "fig9.json", (json.dumps(data, indent=1) + "\n").encode())
    write_if_changed(root / "report.md", fig9_page(data).encode())
    return json.loads((root / "fig9.json").read_text())


def _intervals(series: dict) -> dict:
    return {k: [{m: Interval.from_dict(p[m]) for m in p} for p in pts] for k, pts in series.items()}


def _cells(points: list) -> str:
    return " | ".join(f"TTF {p['ttf']}, autonomy {p['autonomy']}" for p in points)


def fig9_page(data: dict) -> str:
    """``report.md``: the pooled and per-level tables, the paired last-round differences, the notes."""
    pts = _intervals(data["rounds"])
    n = max(len(v) for v in pts.values())
    head = " | ".join(f"round {i}" for i in range(n))
    lines = [f"# Fig. 9 over data iterations ({data['preset']} preset; levels {data['levels']})", "",
             "![fig9](fig9.png)", "", "![fig9 per level](fig9-levels.png)", "",
             f"Mean time to first failure and autonomy, 95 % intervals over episodes ({data['episodes_per_level']} "
             f"episodes of {data['episode_seconds']:g} s per level and round).", "",
             "## Every level pooled", "", f"| way | model | {head} |", "|---|---|" + "---|" * n]
    lines += [f"| {w} | {display_name(k)} | {_cells(p)} |" for (w, k), p in
              ((tuple(key.split('/')), p) for key, p in pts.items())]
    lines += ["", "## Per level", "", f"| way | model | level | {head} |", "|---|---|---|" + "---|" * n]
    for key, levels in data["per_level"].items():
        w, k = key.split("/")
        lines += [f"| {w} | {display_name(k)} | {lv} | {_cells(p)} |" for lv, p in _intervals(levels).items()]
    if data["last_vs_round0"]:
        lines += ["", "## The last round against round 0, paired on the same seeds", "",
                  "| way | model | level | time to failure | autonomy |", "|---|---|---|---|---|"]
        for key, levels in data["last_vs_round0"].items():
            w, k = key.split("/")
            lines += [f"| {w} | {display_name(k)} | {lv} | {d['ttf']['verdict']} | {d['autonomy']['verdict']} |"
                      for lv, d in levels.items()]
    return "\n".join(lines + ["", "## Notes", ""] + [f"- {note}" for note in data["notes"]]) + "\n"
