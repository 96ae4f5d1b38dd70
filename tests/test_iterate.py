"""Fig. 9 over data iterations: a first run for round 0, failures that choose the next round's data,
both ways keep every round and resume, a finished run writes nothing again, bad input refused first."""
import json
from dataclasses import replace

import pytest
import torch

from e2e_course import presets
from e2e_course.cli import main
from e2e_course.data.dataset import open_dataset
from e2e_course.experiments.iterations import (IterationConfig, IterationError, iterations_folder, mix_round,
                                              run_iterations)
from e2e_course.experiments.pipeline import PipelineConfig, plan_models, run_pipeline
from e2e_course.experiments.next_round import (ROUND_RULES, dagger_levels, next_mix_round, rule_for,
                                                weighted_cycle)
from e2e_course.learn.train import TrainConfig, TrainError
from e2e_course.learn.train_one import train_one
from e2e_course.record.collect import collect
from e2e_course.record.config import CollectConfig
from e2e_course.sim.scenarios import CONDITIONS, LEVELS

TINY = replace(presets.PRESETS["quick"], collect_frames=120, episode_seconds=4, train_frames=80, val_frames=30,
               epochs=1, batch_size=32, eval_episodes=2, eval_seconds=2, vehicles_count=4)


@pytest.fixture
def base(tmp_path, monkeypatch):
    monkeypatch.setenv("E2E_COURSE_CACHE", str(tmp_path / "cache"))
    torch.set_num_threads(1)
    collect(tmp_path / "data", CollectConfig.from_preset(TINY, frames=TINY.collect_frames, workers=1, progress=False))
    done = train_one(tmp_path / "data", tmp_path / "pilotnet", TrainConfig.from_preset(TINY, model="pilotnet"),
                     progress=False, log=lambda m: None)
    return TINY, {"pilotnet": done["checkpoint"]}


def every_file(folder):
    return {p: p.stat().st_mtime_ns for p in sorted(folder.rglob("*")) if p.is_file()}


# -- the rules: known failures in, known mix and conditions out ----------------------------------------
def test_failures_per_level_choose_the_next_rounds_mix_and_conditions():
    failures = {"traffic": {"rear-end": 6, "side collision": 0}, "curves": {"right edge": 2, "left edge": 1},
                "lighting": {"left edge": 1}, "cruise": {"driver": 4}}
    choice = next_mix_round(failures, dict(presets.DEFAULT_MIX))
    assert choice.mix == {"lane_center": 35.0, "recovery": 20.0, "braking": 45.0}     # 6 collisions beat 4 departures
    assert choice.conditions == ("dense traffic", "dense traffic", "tight curves", "dusk")
    assert "6 rear-end on traffic" in choice.why and "record in dense traffic, dense traffic, tight curves, dusk" \
        in choice.why and "driver" not in choice.why                    # a NaN model: no recording fixes it
    departures = next_mix_round({"cruise": {"left edge": 3}, "unseen": {"right edge": 1}}, dict(presets.DEFAULT_MIX))
    assert departures.mix["recovery"] == 30.0 and departures.conditions == ("course",)
    calm = next_mix_round({"cruise": {}, "curves": {}}, {"lane_center": 50.0, "recovery": 20.0, "braking": 30.0})
    assert calm.mix == {"lane_center": 50.0, "recovery": 20.0, "braking": 30.0} and calm.conditions == ("course",)


def test_the_rule_table_answers_by_the_levels_settings_and_names_known_conditions():
    assert {r.condition for r in ROUND_RULES} <= set(CONDITIONS)
    assert rule_for("rear-end", "cruise").condition == "dense traffic"
    assert (rule_for("right edge", "curves").strategy, rule_for("right edge", "curves").condition) == \
        ("recovery", "tight curves")
    assert rule_for("rear-end", "lighting").condition == "dusk" and rule_for("left edge", "lag").condition == "course"
    assert rule_for("driver", "cruise") is None and rule_for("intervention", "traffic") is None
    assert weighted_cycle({"a": 1, "b": 9}, 4) == ("b", "b", "b", "a")
    assert weighted_cycle({k: 1 for k in "abcde"}, 4) == tuple("abcde")        # more conditions than slots: each once
    assert dagger_levels({"cruise": {}, "traffic": {"rear-end": 3}, "curves": {"left edge": 1}}, 4) == \
        {"traffic": 3, "curves": 1}
    assert dagger_levels({"cruise": {}, "curves": {}}, 4) == {"cruise": 2, "curves": 2}     # none failed: alike


def test_a_mix_round_records_in_the_conditions_the_failures_chose(tmp_path):
    choice = next_mix_round({"traffic": {"rear-end": 1}, "curves": {"left edge": 1}}, dict(presets.DEFAULT_MIX))
    config = IterationConfig(rounds=1, preset=replace(TINY, collect_frames=4 * 2 * 15 * 2, episode_seconds=2),
                             levels="cruise", progress=False)
    assert mix_round(tmp_path, 1, choice, tmp_path / "data", {}, config, lambda m: None) == {}
    m = open_dataset(tmp_path / "round-1" / "data").manifest
    assert [e["condition"] for e in m["episodes"]] == ["dense traffic", "tight curves"] * 2
    assert m["settings"]["mix"] == choice.mix and set(m["settings"]["conditions"]) == {"dense traffic", "tight curves"}
    other = next_mix_round({"lighting": {"rear-end": 1}}, dict(presets.DEFAULT_MIX))
    with pytest.raises(IterationError, match="was recorded with mix .* in conditions dense traffic, tight curves, "
                                             "this round asks for .* in dusk; remove the folder"):
        mix_round(tmp_path, 1, other, tmp_path / "data", {}, config, lambda m: None)


# -- bad input: one line naming the option and what it accepts, before any work ----------------------------
@pytest.mark.parametrize("args, message", [
    (["--iterations", "11"], "argument --iterations: must be a whole number in [0, 10], got '11'"),
    (["--iterations", "-1"], "argument --iterations: must be a whole number in [0, 10], got '-1'"),
    (["--ways", "mix,boost"], "argument --ways: unknown way 'boost'; expected some of mix, dagger"),
    (["--iteration-levels", "cruise,moon"], "argument --iteration-levels: unknown level 'moon'; levels: cruise"),
])
def test_bad_iteration_options_are_one_line_errors_before_any_work(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as exit_:
        main(["pipeline", "--preset", "quick", "--out", str(tmp_path / "run"), *args])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_an_iteration_config_refuses_what_it_does_not_know():
    with pytest.raises(IterationError, match=r"--iterations must be a whole number from 0 to 10, got 11"):
        IterationConfig(rounds=11)
    with pytest.raises(IterationError, match=r"--ways: unknown way 'boost'; expected some of mix, dagger"):
        IterationConfig(ways=("mix", "boost"))
    with pytest.raises(IterationError, match=r"--iteration-levels: unknown level 'moon'"):
        IterationConfig(levels="moon")
    assert IterationConfig(ways="dagger").ways == ("dagger",)


# -- the whole thing, tiny -----------------------------------------------------------------------------
def test_both_ways_keep_their_rounds_resume_and_a_finished_run_writes_nothing(base, tmp_path):
    p, models = base
    config = IterationConfig(rounds=1, preset=p, levels="cruise", progress=False)
    fig = run_iterations(tmp_path, models, config, log=lambda m: None)
    assert set(fig["rounds"]) == {"mix/pilotnet", "dagger/pilotnet"}
    assert all(len(v) == 2 for v in fig["rounds"].values())          # round 0 and round 1
    assert set(fig["per_level"]["mix/pilotnet"]) == {"cruise"} and len(fig["per_level"]["mix/pilotnet"]["cruise"]) == 2
    paired = fig["last_vs_round0"]["dagger/pilotnet"]["cruise"]
    assert paired["round"] == 1 and set(paired["ttf"]["difference"]) >= {"estimate", "low", "high"}
    assert fig["notes"][0].startswith("round 0: the pipeline's run") and fig["notes"][1].startswith("mix round 1:")
    assert any(n.startswith("dagger round 1, PilotNet: beta 0.5 (beta = 0.5^round") for n in fig["notes"])
    root = tmp_path / "iterations-cruise-pilotnet"          # not the default scope: its own folder
    assert (tmp_path / "eval" / "cruise" / "pilotnet.json").is_file()   # round 0 is the pipeline's evaluation
    assert len(open_dataset(root / "mix" / "round-1" / "data")) == 60
    dagger = open_dataset(root / "dagger" / "round-1" / "pilotnet-data")
    assert len(dagger) == 60 and set(dagger.strategies) == {"dagger"} and dagger.manifest["settings"]["beta"] == 0.5
    assert dagger.manifest["seeds"] == [5000, 5001, 5002, 5003]        # several rollouts, each on its own seed
    hist = json.loads((root / "dagger" / "round-1" / "pilotnet" / "history.json").read_text())
    round0 = json.loads((tmp_path / "pilotnet" / "history.json").read_text())["info"]
    assert hist["info"]["val_frames"] == round0["val_frames"]
    assert hist["info"]["train_frames"] > round0["train_frames"]        # every added frame trains
    warm = hist["info"]["train_config"]
    assert warm["init"] == models["pilotnet"] and warm["epochs"] == max(1, p.epochs // 2)   # from round 0's weights
    report = (root / "report.md").read_text()
    assert "round 1" in report and "## Per level" in report and "paired on the same seeds" in report
    assert (root / "fig9-levels.png").read_bytes()[:4] == b"\x89PNG"
    before = every_file(tmp_path)
    logs = []
    again = run_iterations(tmp_path, models, config, log=logs.append)
    assert again == fig and sum("done earlier" in line for line in logs) == 2       # both rounds' trainings kept
    assert every_file(tmp_path) == before                                 # not one file written or touched


def test_round0_is_a_first_run_in_the_iterations_folder(base, tmp_path):
    p, models = base
    first = replace(p, first_run_frames=45)
    config = IterationConfig(rounds=0, ways=("mix",), preset=first, levels="cruise", progress=False)
    fig = run_iterations(tmp_path, models, config, log=lambda m: None)
    root = tmp_path / "iterations-cruise-pilotnet"
    data = open_dataset(root / "round-0" / "data")
    assert len(data) == 45 and {e["condition"] for e in data.manifest["episodes"]} == {"course"}
    assert data.manifest["settings"]["mix"] == presets.DEFAULT_MIX
    assert (root / "round-0" / "pilotnet" / "best.pt").is_file()
    assert (root / "round-0" / "eval" / "cruise" / "pilotnet.json").is_file()
    assert not (tmp_path / "eval").exists()                          # the pipeline's own run is not round 0
    assert fig["notes"][0].startswith("round 0: a first run, 45 frames recorded on the course alone")
    assert presets.PRESETS["laptop"].first_run_frames == presets.PRESETS["laptop"].collect_frames // 3
    assert presets.PRESETS["quick"].first_run_frames is None


def test_a_finished_run_is_reused_only_with_the_settings_it_was_trained_with(base, tmp_path):
    preset, models = base
    run, quiet = tmp_path / "pilotnet", (lambda m: None)
    before = every_file(run)
    same = train_one(tmp_path / "data", run, TrainConfig.from_preset(preset, model="pilotnet", patience=9),
                     progress=False, log=quiet)
    assert same["checkpoint"] == models["pilotnet"]
    for change, named in [({"epochs": 2}, "epochs=1, asked for 2"), ({"init": models["pilotnet"]}, "warm start"),
                          ({"balance": None}, "balance=")]:
        config = TrainConfig.from_preset(preset, model="pilotnet", **change)
        with pytest.raises(TrainError, match=named):
            train_one(tmp_path / "data", run, config, progress=False, log=quiet)
    assert every_file(run) == before


def test_rounds_from_scratch_keep_a_folder_of_their_own(tmp_path):
    levels, models = "cruise,traffic,curves", ("pilotnet", "efficientnet_lite0")
    assert iterations_folder(tmp_path, levels, models) == tmp_path / "iterations"
    assert iterations_folder(tmp_path, levels, models, warm_start=False) == tmp_path / "iterations-from-scratch"
    scratch = iterations_folder(tmp_path, "cruise", ["pilotnet"], False)
    assert scratch == tmp_path / "iterations-cruise-pilotnet-from-scratch"
    assert PipelineConfig(preset="quick", iterations=1).iteration().warm_start
    assert not PipelineConfig(preset="quick", iterations=1, warm_start=False).iteration().warm_start
    laptop = presets.PRESETS["laptop"]
    assert laptop.round_frames == laptop.first_run_frames // 2 and presets.PRESETS["quick"].round_frames == 1_500


def test_notebook_04_finds_the_laptop_fig9_that_the_pipeline_command_makes():
    scope = presets.PRESETS["laptop"].fig9
    made = PipelineConfig(preset="laptop", iterations=3).iteration()        # e2e-course pipeline --iterations 3
    assert (made.rounds, made.ways, made.levels, made.warm_start) == (scope.rounds, scope.ways, scope.levels, True)
    assert set(scope.models) <= set(plan_models()[0])                      # models every pipeline run trains


def test_the_pipeline_checks_its_iterations_before_it_records_anything(tmp_path):
    with pytest.raises(IterationError, match="--iteration-levels: unknown level 'moon'"):
        run_pipeline(tmp_path / "run", PipelineConfig(preset="quick", iterations=1, iteration_levels="cruise,moon"),
                     log=lambda m: None)
    assert not (tmp_path / "run").exists()
