"""evaluate --suite and compare: paired differences on the same seeds, refused across levels or seeds."""
import json

import pytest

from e2e_course.cli import main


def test_suite_evaluation_and_paired_compare(tmp_path, capsys):
    common = ["--suite", "cruise,unseen", "--preset", "quick", "--episodes", "3", "--duration", "3", "--no-progress"]
    assert main(["evaluate", "--driver", "constant", *common, "--json", str(tmp_path / "c.json")]) == 0
    assert main(["evaluate", "--driver", "expert", *common, "--json", str(tmp_path / "e.json")]) == 0
    suite = json.loads((tmp_path / "e.json").read_text())
    assert set(suite["levels"]) == {"cruise", "unseen"}
    expert = suite["levels"]["unseen"]["drivers"]["expert"]
    assert expert["level"] == "unseen" and [e["seed"] for e in expert["per_episode"]] == [15000, 15001, 15002]
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "e.json"), str(tmp_path / "e.json")]) == 0
    out = capsys.readouterr().out
    assert out.count("no measurable difference") == 4 and "level cruise" in out and "level unseen" in out


def test_compare_refuses_other_levels_or_seeds(tmp_path, capsys):
    one = ["--preset", "quick", "--episodes", "2", "--duration", "2", "--no-progress"]
    assert main(["evaluate", "--driver", "expert", *one, "--json", str(tmp_path / "a.json")]) == 0
    assert main(["evaluate", "--driver", "expert", *one, "--seed", "10100", "--json", str(tmp_path / "b.json")]) == 0
    assert main(["evaluate", "--driver", "expert", *one, "--scenario-config", '{"lanes_count": 3}',
                 "--json", str(tmp_path / "c.json")]) == 0
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 2
    assert "different seeds" in capsys.readouterr().err
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "c.json")]) == 2
    assert "different levels" in capsys.readouterr().err
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "missing.json")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["evaluate", "--driver", "expert", "--suite", "cruise,rain", "--json", str(tmp_path / "x.json")]) == 2
    assert "unknown level 'rain'; levels: cruise, traffic" in capsys.readouterr().err


def test_compare_reads_a_run_folders_one_driver_results(tmp_path, capsys):
    from e2e_course.evaluation.benchmark import CONSTANT, EXPERT, run_suite
    from e2e_course.evaluation.metrics import EvalConfig
    config = EvalConfig.from_preset("quick", episodes=3, seconds=3, levels="cruise", progress=False)
    run_suite({"expert": EXPERT, "constant": CONSTANT}, config, tmp_path, log=None)
    expert, constant = tmp_path / "eval" / "cruise" / "expert.json", tmp_path / "eval" / "cruise" / "constant.json"
    capsys.readouterr()
    assert main(["compare", str(constant), str(expert)]) == 0
    out = capsys.readouterr().out
    assert "expert vs constant on 3 seeds, level cruise" in out
    assert "autonomy over the level, expert: 100.0 %" in out and "autonomy over the level, constant: 0.0 %" in out
    (tmp_path / "empty.json").write_text(json.dumps({"levels": {"cruise": {"drivers": {}}}}))
    assert main(["compare", str(tmp_path / "empty.json"), str(expert)]) == 2
    assert "holds no driver's result" in capsys.readouterr().err


def _result(ttf, level="cruise"):
    """A results file's driver entry, made by the real aggregate (intervals included)."""
    from test_evaluate import trace

    from e2e_course.drive.loop import EpisodeSummary
    from e2e_course.evaluation.metrics import aggregate, episode_metrics, finite_json
    rows = [episode_metrics(EpisodeSummary(k, 10_000 + k, steps=600, time=60.0, collisions=int(t < 60),
                                           failure_times=[t] if t < 60 else [], wall_seconds=1.0, driver_ms=[1.0]),
                            trace([0.1], [25])) for k, t in enumerate(ttf)]
    return {**json.loads(json.dumps(finite_json(aggregate(rows)))), "level": level}


def test_the_report_and_compare_show_the_intervals_the_files_state(tmp_path, capsys):
    from e2e_course.report.run_report import suite_table
    a, b = _result([60, 60, 30, 45]), _result([60, 60, 60, 50])
    b["intervals"]["autonomy_percent"].update(estimate=97.5, low=91.25, high=99.75)    # what the file states
    table = suite_table({"levels": {"cruise": {"drivers": {"a": a, "b": b}}}})
    assert "97.5 [91.2, 99.8]" in table                                              # shown, not recomputed
    (tmp_path / "a.json").write_text(json.dumps(a))
    (tmp_path / "b.json").write_text(json.dumps(b))
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 0
    assert "autonomy over the level, b: 97.5 % [91.2, 99.8]" in capsys.readouterr().out
    del b["intervals"]
    from e2e_course.evaluation.stats import StatsError
    with pytest.raises(StatsError, match="states no interval for .*evaluate it again"):
        suite_table({"levels": {"cruise": {"drivers": {"b": b}}}})
