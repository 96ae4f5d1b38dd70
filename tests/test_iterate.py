"""Fig. 9 over data iterations: both ways run, keep every round and resume."""
import json
from dataclasses import replace

import pytest
import torch

from e2e_course import presets
from e2e_course.record.config import CollectConfig
from e2e_course.record.collect import collect
from e2e_course.data.dataset import open_dataset
from e2e_course.experiments.iterations import IterationConfig, run_iterations
from e2e_course.learn.train import TrainConfig
from e2e_course.learn.train_one import train_one


@pytest.fixture
def base(tmp_path, monkeypatch):
    monkeypatch.setenv("E2E_COURSE_CACHE", str(tmp_path / "cache"))
    torch.set_num_threads(1)
    p = replace(presets.PRESETS["quick"], collect_frames=120, episode_seconds=4, train_frames=80, val_frames=30,
                epochs=1, batch_size=32, eval_episodes=2, eval_seconds=2, vehicles_count=4)
    collect(tmp_path / "data", CollectConfig.from_preset(p, frames=p.collect_frames, workers=1, progress=False))
    done = train_one(tmp_path / "data", tmp_path / "pilotnet", TrainConfig.from_preset(p, model="pilotnet"),
                     progress=False, log=lambda m: None)
    return p, {"pilotnet": done["checkpoint"]}


def test_both_ways_keep_their_rounds_and_resume(base, tmp_path):
    p, models = base
    logs = []
    config = IterationConfig(rounds=1, preset=p, levels="cruise", progress=False)
    fig = run_iterations(tmp_path, models, config, log=logs.append)
    assert set(fig["rounds"]) == {"mix/pilotnet", "dagger/pilotnet"}
    assert all(len(v) == 2 for v in fig["rounds"].values())          # round 0 and round 1
    assert fig["notes"][0].startswith("mix round 1:")
    root = tmp_path / "iterations-cruise-pilotnet"          # not the default scope: its own folder
    assert (tmp_path / "eval" / "cruise" / "pilotnet.json").is_file()   # round 0 is the pipeline's evaluation
    mix_data = open_dataset(root / "mix" / "round-1" / "data")
    dagger = open_dataset(root / "dagger" / "round-1" / "pilotnet-data")
    assert len(mix_data) == 60 and len(dagger) == 60 and set(dagger.strategies) == {"dagger"}
    assert dagger.manifest["settings"]["beta"] == 0.5
    hist = json.loads((root / "dagger" / "round-1" / "pilotnet" / "history.json").read_text())
    round0 = json.loads((tmp_path / "pilotnet" / "history.json").read_text())["info"]
    assert len(hist["info"]["dataset"]) > 0 and hist["info"]["val_frames"] == round0["val_frames"]
    assert hist["info"]["train_frames"] > round0["train_frames"]        # every added frame trains
    assert (root / "fig9.png").read_bytes()[:4] == b"\x89PNG" and "round 1" in (root / "report.md").read_text()
    logs2 = []
    again = run_iterations(tmp_path, models, config, log=logs2.append)
    assert again["rounds"] == fig["rounds"] and fig["bootstrap"]["confidence"] == 0.95
    assert set(fig["rounds"]["mix/pilotnet"][0]["ttf"]) == {"estimate", "low", "high", "confidence", "n", "unit"}
    assert sum("done earlier" in line for line in logs2) == 2          # both rounds' trainings kept


def test_a_round_recorded_with_another_mix_is_refused(base, tmp_path):
    from e2e_course.data.dataset import DatasetError
    from e2e_course.experiments.iterations import mix_round
    p, _ = base
    root = tmp_path / "it"
    collect(root / "round-1" / "data", CollectConfig.from_preset(p, frames=30, mix="100,0,0", workers=1, progress=False))
    with pytest.raises(DatasetError, match="was recorded with mix .*this round asks for"):
        mix_round(root, 1, {"lane_center": 35.0, "recovery": 30.0, "braking": 35.0}, tmp_path / "data",
                  ["pilotnet"], IterationConfig(preset=p, progress=False), lambda m: None)
