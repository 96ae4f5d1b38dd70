"""collect --conditions: the expert records in several road and traffic conditions, one per episode."""
import json

import pytest

from e2e_course.cli import main
from e2e_course.record.collect import collect
from e2e_course.record.config import CollectConfig, check_conditions
from e2e_course.record.expert import ConditionBackends
from e2e_course.data.dataset import DatasetError
from e2e_course.presets import get_preset
from e2e_course.sim.scenarios import CONDITIONS, level_names


def _episodes(out):
    manifest = json.loads((out / "manifest.json").read_text())
    return [(e["episode"], e["condition"]) for e in manifest["episodes"]], manifest["settings"]["conditions"]


def test_episodes_cycle_the_conditions_and_resume_where_the_cycle_was(tmp_path):
    out = tmp_path / "ds"
    collect(out, CollectConfig.from_preset("quick", frames=60, episode_seconds=1, conditions=("course", "tight curves"), workers=1, progress=False))
    episodes, configs = _episodes(out)
    assert episodes == [(0, "course"), (1, "tight curves"), (2, "course"), (3, "tight curves")]
    assert configs["tight curves"] == {"vehicles_count": 12, "curve_radius_scale": 0.5, "s_bends": True}
    collect(out, CollectConfig.from_preset("quick", frames=75, episode_seconds=1, conditions="course,tight curves", workers=1, progress=False))
    assert _episodes(out)[0][-1] == (4, "course")


def test_each_condition_drives_its_own_simulator_with_its_settings():
    worlds = ConditionBackends({"vehicles_count": 12}, {}, ("course", "dense traffic"), "heading", None)
    try:
        course, dense = worlds.backend(0), worlds.backend(1)
        assert worlds.backend(2) is course and dense is not course
        assert dense.scenario["vehicles_count"] == 30 and dense.scenario["cut_in_rate"] == 4.0
        assert course.scenario["vehicles_count"] == 12 and "cut_in_rate" not in course.scenario
    finally:
        worlds.close()


def test_the_users_scenario_settings_override_a_conditions_and_the_condition_the_presets():
    worlds = ConditionBackends({"vehicles_count": 20}, {"vehicles_count": 5}, ("dense traffic",), "heading", None)
    assert worlds.configs["dense traffic"]["vehicles_count"] == 5
    assert worlds.configs["dense traffic"]["traffic_speed"] == CONDITIONS["dense traffic"]["traffic_speed"]
    assert ConditionBackends({"vehicles_count": 20}, {}, ("dense traffic",), "heading", None) \
        .configs["dense traffic"]["vehicles_count"] == 30


def test_presets_name_known_conditions_and_quick_records_the_levels_of_its_suite():
    assert get_preset("quick").collect_conditions == ("course", "tight curves")
    assert level_names(get_preset("quick").suite) == ["cruise", "curves"]
    # dusk and narrow lanes are conditions Fig. 9's mix rounds add when a model fails there, not the pipeline's
    assert get_preset("laptop").collect_conditions == tuple(c for c in CONDITIONS if c not in ("dusk", "narrow lanes"))
    for name in ("quick", "laptop", "paper"):
        assert check_conditions(get_preset(name).collect_conditions)


def test_an_unknown_condition_is_refused_naming_the_option_and_the_known_ones(tmp_path, capsys):
    with pytest.raises(DatasetError, match="--conditions: unknown condition 'fog'; expected names from: course, "
                                           "dense traffic, tight curves"):
        collect(tmp_path / "ds", CollectConfig.from_preset("quick", frames=10, conditions="course,fog", workers=1, progress=False))
    assert not (tmp_path / "ds").exists()
    assert main(["collect", "--out", str(tmp_path / "ds"), "--frames", "10", "--preset", "quick",
                 "--conditions", "snow"]) != 0
    assert "unknown condition 'snow'" in capsys.readouterr().err
