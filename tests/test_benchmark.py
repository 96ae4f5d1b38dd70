"""The benchmark's levels are drivable and separate drivers; suites resume; unknown names are listed."""
from dataclasses import replace

import pytest

from e2e_course import presets
from e2e_course.evaluation.benchmark import (
    CONSTANT,
    EXPERT,
    LEVELS,
    LevelError,
    level_names,
    level_scenario,
    level_seeds,
    levels_table,
    run_job,
    run_suite,
)

SHORT = replace(presets.PRESETS["quick"], eval_episodes=2, eval_seconds=20, vehicles_count=20)


def job(level, spec, preset=SHORT):
    return {"driver": spec["kind"], "spec": spec, "level": level, "scenario": level_scenario(level, preset),
            "view": "dashcam", "seeds": level_seeds(level, preset.eval_episodes), "duration": preset.eval_seconds,
            "frames": False}


@pytest.mark.parametrize("level", list(LEVELS))
def test_every_level_is_drivable_by_the_expert_and_failed_by_the_constant_driver(level):
    expert = run_job(job(level, EXPERT))
    assert expert["autonomy_percent"] >= 99.0, (level, expert["failure_kinds"])
    constant = run_job(job(level, CONSTANT, replace(SHORT, eval_episodes=1)))
    assert constant["autonomy_percent"] < 50.0 and constant["median_time_to_failure_s"] < 12.0


def test_levels_have_their_own_held_out_seeds_and_a_table():
    seeds = [set(level_seeds(n, 10)) for n in LEVELS]
    assert all(not (a & b) for i, a in enumerate(seeds) for b in seeds[i + 1:])
    assert min(min(s) for s in seeds) >= 10_000
    table = levels_table()
    assert all(f"`{n}`" in table for n in LEVELS) and "cut_in_rate" in table


def test_unknown_level_lists_the_known_ones():
    assert level_names("standard") == list(LEVELS) and level_names("cruise,lag") == ["cruise", "lag"]
    with pytest.raises(LevelError, match="unknown level 'rain'; levels: cruise, traffic, curves"):
        level_names("cruise,rain")


def test_a_suite_keeps_its_results_and_resumes(tmp_path):
    tiny = replace(SHORT, eval_episodes=2, eval_seconds=3, vehicles_count=4)
    logs = []
    first = run_suite({"constant": CONSTANT}, "cruise,unseen", tiny, tmp_path, progress=False, log=logs.append)
    assert set(first["levels"]) == {"cruise", "unseen"}
    m = first["levels"]["unseen"]["drivers"]["constant"]
    assert m["episodes"] == 2 and [e["seed"] for e in m["per_episode"]] == level_seeds("unseen", 2)
    assert (tmp_path / "eval" / "unseen" / "constant.json").is_file() and m["gallery"]
    assert (tmp_path / "gallery" / "unseen" / m["gallery"][0]["image"]).read_bytes()[:4] == b"\x89PNG"
    again = run_suite({"constant": CONSTANT}, "cruise,unseen", tiny, tmp_path, progress=False, log=logs.append)
    assert any("2 (driver, level) results evaluated earlier" in line for line in logs)
    assert again["levels"]["unseen"]["drivers"]["constant"]["per_episode"] == m["per_episode"]
