import json
import subprocess
import sys

import numpy as np
import pytest

from e2e_course.cli import COMMANDS, build_parser, main
from e2e_course.commands.common import PIXELS, NumberRange, RegionAction, frame_size
from e2e_course.data.dataset import open_dataset


def test_collect_then_resume_then_info(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["collect", "--frames", "40", "--out", str(out), "--preset", "quick", "--no-progress"]) == 0
    assert len(open_dataset(out)) == 40
    assert main(["collect", "--frames", "70", "--out", str(out), "--preset", "quick", "--no-progress"]) == 0
    ds = open_dataset(out)
    assert len(ds) == 70 and len(set(ds.manifest["seeds"])) == len(ds.manifest["seeds"])
    capsys.readouterr()
    assert main(["dataset-info", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"70 frames in {len(ds.manifest['episodes'])} episodes" in text and "steering" in text and "throttle" in text


def test_user_errors_exit_2_and_write_nothing(tmp_path, capsys, monkeypatch):
    out = tmp_path / "new"
    cases = [(["--mix", "50,50,50"], "sum"),
             (["--scenario-config", '{"lanes_count": 9}'], "--scenario-config: lanes_count must be")]
    for extra, msg in cases:
        assert main(["collect", "--frames", "5", "--out", str(out), "--no-progress", *extra]) == 2
        assert msg in capsys.readouterr().err
        assert not out.exists()
    for extra, msg in [(["--preset", "huge"], "invalid choice: 'huge'"),       # argparse's own checks
                       (["--frames", "0"], "argument --frames: must be a whole number in [1, ")]:
        with pytest.raises(SystemExit) as exit_:
            main(["collect", "--out", str(out), *extra])
        assert exit_.value.code == 2 and msg in capsys.readouterr().err and not out.exists()
    monkeypatch.setenv("E2E_COURSE_PRESET", "huge")
    assert main(["collect", "--out", str(out), "--no-progress"]) == 2
    assert "unknown preset 'huge'" in capsys.readouterr().err and not out.exists()
    assert main(["dataset-info", str(tmp_path)]) == 2
    assert "not a dataset" in capsys.readouterr().err


def test_existing_dataset_with_other_schema_is_refused(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["collect", "--frames", "10", "--out", str(out), "--preset", "quick", "--no-progress"]) == 0
    m = json.loads((out / "manifest.json").read_text())
    m["schema_version"] = 99
    (out / "manifest.json").write_text(json.dumps(m))
    assert main(["collect", "--frames", "20", "--out", str(out), "--no-progress"]) == 2
    assert "schema_version" in capsys.readouterr().err
    assert json.loads((out / "manifest.json").read_text())["schema_version"] == 99


def test_module_entry_point_runs():
    r = subprocess.run([sys.executable, "-m", "e2e_course", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "collect" in r.stdout and "dataset-info" in r.stdout


def test_sample_dataset_is_valid_and_small():
    ds = open_dataset("datasets/sample")
    assert len(ds) == 180 and ds.frame_shape == (88, 200, 3) and ds.manifest["settings"]["view"] == "dashcam"
    assert set(ds.strategies) == {"lane_center", "recovery", "braking"}
    assert np.isfinite(ds.controls).all()
    size = sum(p.stat().st_size for p in ds.root.rglob("*") if p.is_file())
    assert size <= 10 * 1024 * 1024


def _options(command: str):
    """(option string, action) of every option of ``command``'s parser, as the CLI builds it."""
    sub = build_parser(command)._subparsers._group_actions[0].choices[command]
    return [(a.option_strings[-1], a) for a in sub._actions if a.option_strings]


def _outside(allowed: NumberRange) -> tuple[str, str]:
    """A value just below and one just above the range, as typed."""
    step = 1 if allowed.whole else 0.5
    return str(allowed.lo if allowed.lo_open else allowed.lo - step), str(allowed.hi + step)


def _one_line_error(capsys, argv) -> str:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1, err
    return err.strip()


def _range_cases(action):
    """(typed values, the range one of them breaks) for a NumberRange option, each slot of
    ``--region LEFT TOP WIDTH HEIGHT`` on its own."""
    ranges = RegionAction.ranges if isinstance(action, RegionAction) else (action.type,)
    for slot, allowed in enumerate(ranges):
        for bad in _outside(allowed):
            values = [str(r.hi) for r in ranges]
            values[slot] = bad
            yield values, allowed
        assert allowed(str(allowed.hi)) == allowed.hi                  # the ends are in
        assert allowed.lo_open or allowed(str(allowed.lo)) == allowed.lo


WITHOUT_NUMBERS = {"dataset-info", "compare", "fetch-weights"}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_numeric_option_is_range_checked_while_parsing(command, capsys):
    walked = []
    for option, action in _options(command):
        assert action.type not in (int, float), f"{command} {option}: type={action.type.__name__} has no range"
        if isinstance(action.type, NumberRange) or isinstance(action, RegionAction):
            for values, allowed in _range_cases(action):
                line = _one_line_error(capsys, [command, option, *values])
                assert line.startswith(f"e2e-course {command}: error: argument {option}: ")
                assert allowed.describe() in line, line
                walked.append(option)
        elif action.type is frame_size:
            for value in (f"{PIXELS.lo - 1}x10", f"10x{PIXELS.hi + 1}", "320by180"):
                line = _one_line_error(capsys, [command, option, value])
                assert line.startswith(f"e2e-course {command}: error: argument {option}: wants WIDTH")
                assert repr(value) in line
                walked.append(option)
    assert bool(walked) == (command not in WITHOUT_NUMBERS), walked


def test_an_out_of_range_option_stops_before_any_work(tmp_path, capsys):
    out = tmp_path / "ds"
    line = _one_line_error(capsys, ["collect", "--out", str(out), "--frames", "5", "--workers", "0"])
    assert line == ("e2e-course collect: error: argument --workers: must be a whole number in [1, 64], got '0' "
                    "(see e2e-course collect --help)")
    assert not out.exists()
    line = _one_line_error(capsys, ["train", "--data", str(tmp_path), "--model", "pilotnet", "--out", str(out),
                                    "--lr", "nan"])
    assert "argument --lr: must be a number in (0, 1], got 'nan'" in line and not out.exists()
