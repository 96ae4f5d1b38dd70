"""The pipeline main job end to end (quick preset, shrunk) and ``e2e-course drive --video``."""
import json
from dataclasses import replace

import pytest
import torch
from PIL import Image

from e2e_course import presets
from e2e_course.learn.checkpoint import make_meta, save_checkpoint
from e2e_course.cli import main
from e2e_course.data.dataset import open_dataset
from e2e_course.evaluation.metrics import METRIC_KEYS
from e2e_course.learn.models import PilotNet
from e2e_course.experiments.pipeline import PipelineConfig, run_pipeline
from e2e_course.data.preprocess import default_config

DRIVERS = ("pilotnet", "efficientnet_lite0", "vgg19", "expert", "constant")


@pytest.fixture
def tiny_quick(monkeypatch, tmp_path):
    """The quick preset made smaller still (a Preset object goes wherever a name does)."""
    small = replace(presets.PRESETS["quick"], collect_frames=150, episode_seconds=5, train_frames=100,
                    val_frames=40, epochs=1, batch_size=32, eval_episodes=1, eval_seconds=3, vehicles_count=6)
    monkeypatch.setenv("E2E_COURSE_CACHE", str(tmp_path / "cache"))     # a cold VGG-19 feature cache
    torch.set_num_threads(min(torch.get_num_threads(), 2))
    return small


@pytest.mark.filterwarnings("ignore::e2e_course.learn.weights.RandomInitWarning")
def test_pipeline_quick_end_to_end_and_resume(tiny_quick, tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "no_weights_here"))
    out = tmp_path / "run"
    log1: list[str] = []
    config = PipelineConfig(preset=tiny_quick, allow_random_init=True, levels="cruise,lag", progress=False)
    first = run_pipeline(out, config, log=log1.append)
    for name in ("report.md", "metrics.json", "loss_curves.png", "benchmark.png", "traces.png", "steering_bias.png",
                 "pilotnet/best.pt", "efficientnet_lite0/best.pt", "vgg19/best.pt", "pilotnet/pipeline_done.json",
                 "vgg19/history.json"):
        assert (out / name).is_file(), name
    for name in ("loss_curves.png", "benchmark.png", "traces.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    suite = first["suite"]["levels"]
    assert sorted(suite) == ["cruise", "lag"]
    on_disk = json.loads((out / "metrics.json").read_text())
    for level in ("cruise", "lag"):
        assert sorted(suite[level]["drivers"]) == sorted(DRIVERS)
        for name in DRIVERS:
            assert set(METRIC_KEYS) <= set(on_disk["suite"]["levels"][level]["drivers"][name]), name
            assert suite[level]["drivers"][name]["episodes"] == 1
            assert (out / "eval" / level / f"{name}.json").is_file()
    expert = suite["cruise"]["drivers"]["expert"]
    assert expert["collisions"] == 0 and expert["lane_departures"] == 0   # 3 s on a held-out seed
    assert expert["elapsed_s"] == pytest.approx(3.0, abs=0.1)
    report = (out / "report.md").read_text()
    assert "VGG-19 (random filters)" in report and "quick preset" in report and "EfficientNet-Lite0 |" in report
    assert "![benchmark](benchmark.png)" in report and "| cruise | PilotNet |" in report and "[" in report
    assert any("RANDOM FILTERS" in line for line in log1)
    from e2e_course.evaluation.stats import intervals_of
    stated = intervals_of(on_disk["suite"]["levels"]["cruise"]["drivers"]["pilotnet"])    # metrics.json states them
    iv = stated["autonomy_percent"]
    assert f"{iv.estimate:.1f} [{iv.low:.1f}, {iv.high:.1f}]" in report         # the report shows what it states
    assert main(["compare", str(out / "metrics.json"), str(out / "metrics.json"), "--driver-a", "pilotnet",
                 "--driver-b", "expert"]) == 0
    assert first["training"]["efficientnet_lite0"]["pretrained"] is True
    frames = len(open_dataset(out / "data"))
    assert frames == 150
    evals = {n: (out / "eval" / "lag" / f"{n}.json").stat().st_mtime_ns for n in DRIVERS}
    best = (out / "pilotnet" / "best.pt").stat().st_mtime_ns

    log2: list[str] = []
    second = run_pipeline(out, config, log=log2.append)
    assert any("train pilotnet: done earlier" in line for line in log2)
    assert any("train vgg19: done earlier" in line for line in log2)
    assert not any(line.startswith("[2/5] train pilotnet ->") for line in log2)
    assert any("10 (driver, level) results evaluated earlier" in line for line in log2)
    assert len(open_dataset(out / "data")) == frames
    assert (out / "pilotnet" / "best.pt").stat().st_mtime_ns == best
    assert {n: (out / "eval" / "lag" / f"{n}.json").stat().st_mtime_ns for n in DRIVERS} == evals
    assert second["suite"]["levels"]["cruise"]["drivers"]["pilotnet"]["median_time_to_failure_s"] == \
        suite["cruise"]["drivers"]["pilotnet"]["median_time_to_failure_s"]


def test_drive_command_writes_a_gif(tmp_path, capsys):
    torch.manual_seed(0)
    model = PilotNet()
    config = default_config((88, 200, 3), "dashcam")
    ckpt = save_checkpoint(tmp_path / "best.pt", model,
                           make_meta(model, config.to_dict(), "test", 1, 0.1, frame_shape=[88, 200, 3],
                                     backend="highway", view="dashcam"))
    gif = tmp_path / "out.gif"
    rc = main(["drive", "--checkpoint", str(ckpt), "--video", str(gif), "--duration", "3",
               "--scenario-config", '{"vehicles_count": 4}'])
    assert rc == 0
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    with Image.open(gif) as im:
        assert im.size == (200 * 3, 88 * 3)          # the dashcam at scale 3, with its top-down inset
        assert im.n_frames > 10                      # 3 s at 15 FPS, identical frames may merge
    assert "video written to" in capsys.readouterr().out


def test_drive_refuses_a_checkpoint_of_another_view_naming_both(tmp_path, capsys):
    model = PilotNet()
    config = default_config((66, 232, 3), "heading")
    ckpt = save_checkpoint(tmp_path / "best.pt", model,
                           make_meta(model, config.to_dict(), "test", 1, 0.1, frame_shape=[66, 232, 3],
                                     backend="highway", view="heading"))
    assert main(["drive", "--checkpoint", str(ckpt), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "trained on the 'heading' view" in err and "'dashcam'" in err
