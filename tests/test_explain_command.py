"""``e2e-course explain`` and ``drive --saliency`` (notebook 06): files written, bad input refused in one line."""
import json

import pytest
import torch
from PIL import Image

from e2e_course.learn.checkpoint import make_meta, save_checkpoint
from e2e_course.cli import main
from e2e_course.learn.models import PilotNet
from e2e_course.data.preprocess import default_config

PNG = b"\x89PNG\r\n\x1a\n"
JSON_KEYS = {"checkpoint", "model_kind", "method", "output", "source", "view", "frames", "randomization",
             "class_shares", "class_shares_meaningful", "method_choice", "map_grid", "layer", "checks_tried", "seconds"}


pytestmark = pytest.mark.usefixtures("one_thread")


def checkpoint(path, view="dashcam", shape=(88, 200, 3)):
    torch.manual_seed(0)
    model = PilotNet()
    config = default_config(shape, view)
    return save_checkpoint(path, model, make_meta(model, config.to_dict(), "test", 1, 0.1, frame_shape=list(shape),
                                                  backend="highway", view=view))


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return checkpoint(tmp_path_factory.mktemp("ckpt") / "best.pt")


def written(out, n):
    for i in range(n):
        assert (out / f"overlay-{i:02d}.png").read_bytes()[:8] == PNG
    assert not (out / f"overlay-{n:02d}.png").exists()
    assert (out / "summary.png").read_bytes()[:8] == PNG
    summary = json.loads((out / "explain.json").read_text())
    assert set(summary) == JSON_KEYS and len(summary["frames"]) == n
    assert set(summary["randomization"]) == {"correlation", "threshold", "passed", "verdict"}
    return summary


def test_explain_on_a_dataset_writes_overlays_summary_and_json(ckpt, tmp_path, capsys):
    out = tmp_path / "ex"
    assert main(["explain", "--checkpoint", str(ckpt), "--data", "datasets/sample", "--out", str(out),
                 "--frames", "3"]) == 0
    summary = written(out, 3)
    assert summary["class_shares"] is None and summary["view"] == "dashcam"
    # the default: the first of Grad-CAM, occlusion whose randomisation check passes, and it says so
    tried = list(summary["checks_tried"])
    assert tried in (["gradcam"], ["gradcam", "occlusion"]) and summary["method"] == tried[-1]
    assert summary["randomization"]["passed"] == ("chosen by default" in summary["method_choice"])
    if summary["method"] == "gradcam":
        assert summary["layer"] == "conv.5" and summary["map_grid"] == [5, 22]
    assert {f["strategy"] for f in summary["frames"]} == {"lane_center", "recovery", "braking"}   # one of each
    assert all(len(f["predicted"]) == 2 and len(f["label"]) == 2 for f in summary["frames"])
    with Image.open(out / "overlay-00.png") as im:
        assert im.size == (400, 176)                                  # the whole frame, twice its size
    printed = capsys.readouterr().out
    assert f"sanity check: {summary['method']}" in printed and f"method: {summary['method_choice']}" in printed


def test_explain_with_vbp_says_it_was_asked(ckpt, tmp_path, capsys):
    out = tmp_path / "ex"
    assert main(["explain", "--checkpoint", str(ckpt), "--data", "datasets/sample", "--out", str(out),
                 "--frames", "2", "--method", "vbp"]) == 0
    summary = written(out, 2)
    assert summary["method"] == "vbp" and list(summary["checks_tried"]) == ["vbp"] and summary["layer"] is None
    assert summary["method_choice"] == "VisualBackProp (31x98 map), as asked"
    assert "sanity check: vbp" in capsys.readouterr().out


def test_explain_with_a_seed_drives_the_expert_and_shares_the_saliency_by_class(ckpt, tmp_path, capsys):
    out = tmp_path / "ex"
    assert main(["explain", "--checkpoint", str(ckpt), "--seed", "0", "--out", str(out), "--frames", "3",
                 "--method", "gradcam", "--output", "throttle", "--preset", "quick"]) == 0
    summary = written(out, 3)
    assert sorted(f["strategy"] for f in summary["frames"]) == ["braking", "lane_center", "recovery"]
    shares = summary["class_shares"]
    assert set(shares) == {"all", "lane_center", "recovery", "braking"}
    classes = shares["all"]["classes"]
    assert set(classes) == {"marking", "road", "vehicle", "sky", "grass", "shoulder"}
    assert sum(c["pixels"] for c in classes.values()) == pytest.approx(1.0)
    assert summary["output"] == "throttle" and summary["source"] == "expert drive from seed 0"
    assert summary["class_shares_meaningful"] is True and shares["all"]["map_grid"] == [5, 22]
    assert "most salient classes" in capsys.readouterr().out or shares["all"]["empty_maps"] == 3


def test_explain_refuses_a_dataset_of_another_view_naming_both(tmp_path, capsys):
    heading = checkpoint(tmp_path / "heading.pt", "heading", (66, 232, 3))
    assert main(["explain", "--checkpoint", str(heading), "--data", "datasets/sample", "--out",
                 str(tmp_path / "ex")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "'dashcam' view, frames (88, 200, 3)" in err and "'heading' view, frames (66, 232, 3)" in err
    assert not (tmp_path / "ex").exists()                             # refused before any work


def test_explain_unknown_method_or_output_is_one_line(ckpt, tmp_path, capsys):
    cases = {"--method": ("lime", "--method 'lime' unknown; expected auto or one of vbp, gradcam, occlusion"),
             "--output": ("brake", "--output 'brake' unknown; expected one of steering, throttle")}
    for option, (value, expected) in cases.items():
        assert main(["explain", "--checkpoint", str(ckpt), "--data", "datasets/sample", "--out",
                     str(tmp_path / "ex"), option, value]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and expected in err


def test_drive_with_saliency_writes_a_gif(ckpt, tmp_path, capsys):
    gif = tmp_path / "out.gif"
    assert main(["drive", "--checkpoint", str(ckpt), "--video", str(gif), "--saliency", "vbp", "--duration", "2",
                 "--scenario-config", '{"vehicles_count": 4}']) == 0
    with Image.open(gif) as im:
        assert im.size == (200 * 3, 88 * 3) and im.n_frames > 5
    assert "video written to" in capsys.readouterr().out


def test_drive_saliency_errors_are_one_line(ckpt, tmp_path, capsys):
    assert main(["drive", "--checkpoint", str(ckpt), "--saliency", "vbp", "--duration", "1"]) == 2
    assert "--saliency draws the map on the video: add --video" in capsys.readouterr().err
    assert main(["drive", "--checkpoint", str(ckpt), "--video", str(tmp_path / "x.gif"), "--saliency", "lime",
                 "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--saliency 'lime' unknown" in err
