import json
import subprocess
import sys

import numpy as np
import pytest

from e2e_course.cli import main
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
    cases = [(["--mix", "50,50,50"], "sum"), (["--frames", "0"], "--frames must be at least 1"),
             (["--scenario-config", '{"lanes_count": 9}'], "--scenario-config: lanes_count must be")]
    for extra, msg in cases:
        assert main(["collect", "--frames", "5", "--out", str(out), "--no-progress", *extra]) == 2
        assert msg in capsys.readouterr().err
        assert not out.exists()
    with pytest.raises(SystemExit) as exit_:          # argparse's own check of --preset's choices
        main(["collect", "--out", str(out), "--preset", "huge"])
    assert exit_.value.code == 2 and "invalid choice: 'huge'" in capsys.readouterr().err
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
