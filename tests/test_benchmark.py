"""The benchmark's levels are drivable and separate drivers; suites resume; unknown names are listed."""
import json
from dataclasses import replace

import pytest

from e2e_course.evaluation.benchmark import CONSTANT, EXPERT, run_job, run_suite
from e2e_course.evaluation.metrics import EvalConfig
from e2e_course.evaluation.stats import intervals_of
from e2e_course.sim.scenarios import (
    EVAL_SEED_BASE,
    LEVEL_SEED_STRIDE,
    LEVELS,
    SUITES,
    TAKEOVER_SEED_BASE,
    LevelError,
    level_names,
    level_scenario,
    levels_table,
)

SHORT = EvalConfig.from_preset("quick", episodes=2, seconds=20, vehicles_count=20, progress=False)


def job(level, spec, config=SHORT):
    return {"driver": spec["kind"], "spec": spec, "level": level, "config": config,
            "scenario": level_scenario(level, config.vehicles_count, config.seconds),
            "view": config.view, "seeds": LEVELS[level].seeds(config.episodes), "frames": False}


@pytest.mark.parametrize("level", list(LEVELS))
def test_every_level_is_drivable_by_the_expert_and_failed_by_the_constant_driver(level):
    expert = run_job(job(level, EXPERT))
    assert expert["autonomy_percent"] >= 99.0, (level, expert["failure_kinds"])
    constant = run_job(job(level, CONSTANT, replace(SHORT, episodes=1)))
    assert constant["autonomy_percent"] < 50.0 and constant["median_time_to_failure_s"] < 12.0


def test_levels_have_their_own_held_out_seeds_and_a_table():
    seeds = [set(LEVELS[n].seeds(LEVEL_SEED_STRIDE)) for n in LEVELS]
    assert all(not (a & b) for i, a in enumerate(seeds) for b in seeds[i + 1:])
    assert min(min(s) for s in seeds) >= EVAL_SEED_BASE and max(max(s) for s in seeds) < TAKEOVER_SEED_BASE
    for suite in ("standard", "hard"):
        table = levels_table(suite)
        assert all(f"`{n}`" in table for n in SUITES[suite]) and table.count("\n") == len(SUITES[suite]) + 1
    assert "cut_in_rate" in levels_table() and "`narrow`" not in levels_table()     # the default: standard


def test_the_standard_suite_keeps_its_six_levels_and_their_seeds_and_hard_comes_after():
    standard = ("cruise", "traffic", "curves", "lighting", "lag", "unseen")
    assert SUITES["standard"] == standard and list(LEVELS)[:6] == list(standard)
    assert [LEVELS[n].seeds(2) for n in standard] == [[10_000 + 1_000 * k, 10_001 + 1_000 * k] for k in range(6)]
    assert set(SUITES["hard"]) == set(LEVELS) - set(standard) and len(SUITES["hard"]) >= 3
    assert LEVELS["narrow"]["lane_width"] == 2.5 and {**LEVELS["rush-hour"]} == {
        "vehicles_count": 45, "traffic_speed": [10.0, 16.0], "cut_in_rate": 8.0}


def test_unknown_level_lists_the_known_ones():
    assert level_names("standard") == list(SUITES["standard"]) and level_names("cruise,lag") == ["cruise", "lag"]
    assert level_names("hard") == list(SUITES["hard"])
    with pytest.raises(LevelError, match="unknown level 'rain'; levels: cruise, traffic, curves"):
        level_names("cruise,rain")


def test_a_suite_keeps_its_results_and_resumes(tmp_path):
    tiny = replace(SHORT, episodes=2, seconds=3, vehicles_count=4, levels="cruise,unseen")
    logs = []
    first = run_suite({"constant": CONSTANT}, tiny, tmp_path, log=logs.append)
    assert set(first["levels"]) == {"cruise", "unseen"}
    m = first["levels"]["unseen"]["drivers"]["constant"]
    assert m["episodes"] == 2 and [e["seed"] for e in m["per_episode"]] == LEVELS["unseen"].seeds(2)
    assert (tmp_path / "eval" / "unseen" / "constant.json").is_file() and m["gallery"]
    assert (tmp_path / "gallery" / "unseen" / m["gallery"][0]["image"]).read_bytes()[:4] == b"\x89PNG"
    again = run_suite({"constant": CONSTANT}, tiny, tmp_path, log=logs.append)
    assert any("2 (driver, level) results evaluated earlier" in line for line in logs)
    assert again["levels"]["unseen"]["drivers"]["constant"]["per_episode"] == m["per_episode"]


def test_each_result_file_states_its_intervals_and_older_files_are_redone(tmp_path):
    tiny = replace(SHORT, episodes=2, seconds=3, vehicles_count=4, levels="cruise")
    run_suite({"constant": CONSTANT}, tiny, tmp_path, log=None)
    path = tmp_path / "eval" / "cruise" / "constant.json"
    saved = json.loads(path.read_text())
    assert saved["bootstrap"]["method"] == "BCa" and saved["bootstrap"]["resamples"] == 9999
    stated = intervals_of(saved)
    assert stated["median_time_to_failure_s"].estimate == pytest.approx(saved["median_time_to_failure_s"])
    assert stated["autonomy_percent"].low <= saved["autonomy_percent"] <= stated["autonomy_percent"].high
    older = {k: v for k, v in saved.items() if k not in ("intervals", "bootstrap")}
    older["settings"] = {k: v for k, v in saved["settings"].items() if k != "results_format"}
    path.write_text(json.dumps(older))
    logs = []
    again = run_suite({"constant": CONSTANT}, tiny, tmp_path, log=logs.append)
    assert not logs and "intervals" in json.loads(path.read_text())       # an older result is evaluated again
    timed = ("fps", "latency_ms_p50", "latency_ms_p95")        # wall-clock: the rest is the same drive again
    assert [{k: v for k, v in e.items() if k not in timed} for e in again["levels"]["cruise"]["drivers"]["constant"]
            ["per_episode"]] == [{k: v for k, v in e.items() if k not in timed} for e in saved["per_episode"]]


def test_scenarios_are_one_table_of_named_overrides():
    from e2e_course.presets import PRESETS
    from e2e_course.sim.scenarios import CONDITIONS, SCENARIOS, check_scenario
    assert set(SCENARIOS) == set(CONDITIONS) | set(LEVELS) and not set(CONDITIONS) & set(LEVELS)
    assert {s.purpose for s in CONDITIONS.values()} == {"collect"} and all(s.seed_base == 0 for s in CONDITIONS.values())
    for s in SCENARIOS.values():
        assert check_scenario(dict(s), where=s.name) == dict(s) and s.doc
    assert {**LEVELS["curves"]} == {"curve_radius_scale": 0.5, "s_bends": True} == dict(CONDITIONS["tight curves"])
    assert all(set(p.collect_conditions) <= set(CONDITIONS) for p in PRESETS.values())


def test_a_model_is_not_driven_on_black_frames():
    spec = {"kind": "model", "checkpoint": "unused.pt", "gain": 1.5, "cap": 0.6}
    with pytest.raises(ValueError, match="job 'model': frames=False gives black frames, and a model driving on them "
                                         "is blind"):
        run_job(job("cruise", spec))
