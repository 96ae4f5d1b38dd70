"""The notebooks share one run folder per preset: a notebook run after another reuses its work."""
from dataclasses import replace

import pytest
import torch

from e2e_course import notebook, presets
from e2e_course.data.dataset import open_dataset


@pytest.fixture
def course(tmp_path, monkeypatch):
    """A course checkout in a temp folder, the notebooks' working directory inside it."""
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    monkeypatch.chdir(tmp_path / "notebooks")
    monkeypatch.setenv("E2E_COURSE_CACHE", str(tmp_path / "cache"))
    tiny = replace(presets.PRESETS["quick"], name="quick", collect_frames=60, episode_seconds=3, train_frames=40,
                   val_frames=15, epochs=1, batch_size=16)
    monkeypatch.setitem(presets.PRESETS, "quick", tiny)
    torch.set_num_threads(1)
    return tmp_path


def test_the_run_folder_is_at_the_top_of_the_course_and_paths_are_shown_relative(course):
    folder = notebook.run_folder("quick")
    assert folder == course / "runs" / "quick" and folder.is_dir()
    assert notebook.shown(folder / "data") == "runs/quick/data"


def test_a_second_notebook_reuses_the_data_and_the_model(course):
    data = notebook.ensure_data("quick")
    stamp = (data / "manifest.json").stat().st_mtime_ns
    assert len(open_dataset(data)) == 60
    again = notebook.ensure_data("quick")                       # the next notebook: nothing recorded again
    assert again == data and (data / "manifest.json").stat().st_mtime_ns == stamp
    ckpt = notebook.ensure_model("pilotnet", "quick")
    made = ckpt.stat().st_mtime_ns
    assert notebook.ensure_model("pilotnet", "quick") == ckpt and ckpt.stat().st_mtime_ns == made
    assert ckpt == course / "runs" / "quick" / "pilotnet" / "best.pt"


def test_a_run_folder_holding_another_presets_run_is_refused_and_left_alone(course, monkeypatch):
    folder = notebook.run_folder("quick")
    assert (folder / presets.RUN_MARK).is_file()
    (course / "runs" / "laptop").mkdir()
    (course / "runs" / "laptop" / presets.RUN_MARK).write_bytes((folder / presets.RUN_MARK).read_bytes())
    marked = sorted(p.name for p in (course / "runs" / "laptop").iterdir())
    with pytest.raises(presets.PresetError) as err:
        notebook.ensure_data("laptop")
    message = str(err.value)
    assert "\n" not in message and "'quick' run" in message and "'laptop'" in message
    assert "E2E_COURSE_PRESET=quick" in message and str(course) not in message
    assert sorted(p.name for p in (course / "runs" / "laptop").iterdir()) == marked    # nothing recorded there


def test_the_pipeline_refuses_another_presets_run_folder_before_recording(course):
    from e2e_course.experiments.pipeline import PipelineConfig, run_pipeline
    notebook.run_folder("quick")
    with pytest.raises(presets.PresetError, match="'quick' run, not a 'laptop' one"):
        run_pipeline(course / "runs" / "quick", PipelineConfig(preset="laptop", progress=False), log=lambda m: None)
    assert not (course / "runs" / "quick" / "data").exists()
