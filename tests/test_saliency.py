"""Where the model looks on the course's frames (e2e_course.explain.maps, notebook 06)."""
import copy

import numpy as np
import pytest
import torch
from PIL import Image
from torch import nn

from e2e_course.sim import dashcam
from e2e_course.evaluation.benchmark import model_spec, run_job
from e2e_course.evaluation.metrics import EvalConfig
from e2e_course.sim.scenarios import LEVELS, level_scenario
from e2e_course.learn.checkpoint import make_meta, save_checkpoint
from e2e_course.exercises.saliency import (
    check_braking_vehicles,
    check_head_randomisation,
    check_sky_share,
    check_vbp_map_sizes,
    pilotnet_map_sizes,
)
from e2e_course.explain.methods import (
    ExplainError,
    crop_class_map,
    grad_cam,
    map_grid,
    randomization_check,
    rank_correlation,
    saliency,
    visual_backprop,
)
from e2e_course.learn.models import PilotNet
from e2e_course.data.preprocess import default_config
from e2e_course.explain.maps import (
    GROUPS,
    Explainer,
    check_method,
    check_output,
    class_shares,
    drive_expert,
    format_shares,
    pick_indices,
    plot_class_shares,
    recolour_sky,
    where_it_looks,
)

CONFIG = default_config((88, 200, 3), "dashcam")


pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def expert_frames():
    """Two frames of each strategy from a short expert drive, with class maps and shifted views (~3 s)."""
    return drive_expert(seed=0, per_strategy=2, every=4, scenario={"vehicles_count": 6}, preset="quick",
                        shift_m=0.5)


@pytest.fixture(scope="module")
def pilotnet():
    torch.manual_seed(0)
    return Explainer(PilotNet(), CONFIG, "vbp", name="pilotnet", threads=1)


def test_pick_indices_takes_turns_and_spreads_over_time():
    strategies = np.array(["lane_center"] * 10 + ["braking"] * 4 + ["recovery"] * 2 + ["human"])
    idx = pick_indices(strategies, 7)
    picked = strategies[idx].tolist()
    assert picked.count("lane_center") == 2 and picked.count("recovery") == 2 and picked.count("braking") == 2
    assert picked.count("human") == 1 and list(idx) == sorted(idx)
    assert 0 in idx and 9 in idx                                 # lane keeping: its first and last frame
    assert len(pick_indices(strategies, 100)) == len(strategies)
    with pytest.raises(ExplainError, match="--frames must be at least 1"):
        pick_indices(strategies, 0)


def test_expert_drive_keeps_frames_of_every_strategy_with_their_class_maps(expert_frames):
    fs = expert_frames
    assert sorted(fs.strategies.tolist()) == sorted(list(GROUPS) * 2)
    assert fs.frames.shape == (6, 88, 200, 3) and fs.class_maps.shape == (6, 88, 200)
    assert fs.shifted.shape == fs.frames.shape and not np.array_equal(fs.shifted, fs.frames)
    assert fs.class_maps.dtype == np.uint8 and fs.class_maps.max() < len(dashcam.CLASSES)
    present = {dashcam.CLASSES[c] for c in np.unique(fs.class_maps)}
    assert {"sky", "road", "marking", "grass"} <= present
    # the class map is the frame's: the sky is the top rows, the road fills the bottom centre
    assert (fs.class_maps[:, 0] == dashcam.SKY).all() and (fs.class_maps[:, -1, 100] != dashcam.SKY).all()
    assert fs.group("braking").frames.shape[0] == 2 and len(fs.pick(3)) == 3


def test_class_maps_are_cropped_and_resized_as_the_frames(expert_frames, pilotnet):
    cropped = pilotnet.class_maps(expert_frames.class_maps)
    top, bottom, _, _ = CONFIG.crop_box((88, 200))
    assert cropped.shape == (6, 66, 200)
    np.testing.assert_array_equal(cropped, crop_class_map(expert_frames.class_maps, top, bottom))
    np.testing.assert_array_equal(cropped, expert_frames.class_maps[:, top:bottom])      # 66 rows: no resize
    assert pilotnet.seen(expert_frames.frames).shape == (6, 66, 200, 3)


def test_saliency_by_class_on_rendered_frames_sums_to_one_per_method(expert_frames, pilotnet):
    results = where_it_looks({"pilotnet": pilotnet}, expert_frames, methods=("vbp", "gradcam", "occlusion"))
    present = set(np.unique(pilotnet.class_maps(expert_frames.class_maps)).tolist())
    for method, shares in results["pilotnet"].items():
        assert shares.sums_to_one(), method
        assert set(shares.groups) == {"all", *GROUPS} and shares.frames["all"] == 6
        every = shares["all"]
        assert shares.empty["all"] < 6, method                      # some evidence to share out
        assert sum(s.saliency for s in every.values()) == pytest.approx(1.0)
        assert {s.code for s in every.values() if s.pixels > 0} == present
        assert all(s.saliency == 0 for s in every.values() if s.code not in present)
    table = format_shares(results)
    assert "VisualBackProp" in table and "Grad-CAM" in table and "lane keeping" in table and "marking" in table
    assert {m: s.grid for m, s in results["pilotnet"].items()} == {"vbp": (31, 98), "gradcam": (5, 22),
                                                                  "occlusion": (10, 19)}
    assert all(s.meaningful for s in results["pilotnet"].values()) and "not meaningful" not in table


def test_a_map_too_short_to_read_by_class_is_flagged(expert_frames, pilotnet):
    x = pilotnet.inputs(expert_frames.frames)
    last = pilotnet.model.conv[9]                                   # PilotNet's last conv map: one row of 18
    maps = grad_cam(pilotnet.model, x, layers=[last])
    grid = map_grid(pilotnet.model, x, "gradcam", layers=[last])
    shares = class_shares(maps, pilotnet.class_maps(expert_frames.class_maps), expert_frames.strategies, grid)
    assert grid == (1, 18) and not shares.meaningful and shares.to_json()["all"]["meaningful"] is False
    table = format_shares({"pilotnet": {"gradcam": shares}})
    assert "1x18" in table and table.count("not meaningful") == len(shares.groups)
    assert "not meaningful" in plot_class_shares(shares).axes[0].get_title()


def test_shares_count_empty_maps_and_keep_their_sum_honest():
    classes = np.zeros((3, 2, 2), np.uint8)
    classes[:, 1] = dashcam.ROAD
    maps = np.zeros((3, 2, 2), np.float32)
    maps[0, 1] = 1.0
    shares = class_shares(maps, classes, np.array(["lane_center", "braking", "braking"]))
    assert shares.empty == {"all": 2, "lane_center": 0, "braking": 2}
    assert shares["lane_center"]["road"].saliency == 1.0 and shares["braking"]["road"].saliency == 0.0
    assert shares.sums_to_one()
    assert shares.to_json(["road"])["braking"] == {"frames": 2, "empty_maps": 2, "map_grid": None, "meaningful": True,
                                                   "classes": {
        "road": {"saliency": 0.0, "pixels": 0.5, "enrichment": 0.0}}}


def test_randomization_check_cannot_pass_on_empty_maps():
    dead = PilotNet()
    with torch.no_grad():
        dead.conv[8].weight.zero_()
        dead.conv[8].bias.fill_(-5.0)          # ELU(-5) < 0 everywhere: the positive average is 0
    check = randomization_check(dead, torch.randn(2, 3, 66, 200), "vbp")
    assert not check.passed and not check.decided and check.empty == 2
    assert "cannot tell" in check.verdict and "all 2 frames" in check.verdict


def test_overlay_is_the_frame_size_and_dims_what_the_model_does_not_see(expert_frames, pilotnet):
    frame = expert_frames.frames[0]
    img = pilotnet(frame)
    top = CONFIG.crop_box(frame.shape)[0]
    assert img.shape == frame.shape and img.dtype == np.uint8
    assert img[:top].mean() < 0.6 * frame[:top].mean()            # the sky above the crop, dimmed
    assert not np.array_equal(img[top:], frame[top:])


def test_sky_recoloured_only_where_the_class_map_says_sky(expert_frames):
    changed = recolour_sky(expert_frames.frames, expert_frames.class_maps)
    sky = expert_frames.class_maps == dashcam.SKY
    assert (changed[sky] == (150, 120, 200)).all()
    np.testing.assert_array_equal(changed[~sky], expert_frames.frames[~sky])


def test_bad_requests_name_the_option():
    with pytest.raises(ExplainError, match="--method 'lime' unknown; expected one of vbp, gradcam, occlusion"):
        check_method("lime")
    with pytest.raises(ExplainError, match="--output 'brake' unknown; expected one of steering, throttle"):
        check_output("brake")
    assert check_output("throttle") == 1
    mlp = nn.Sequential(nn.Flatten(), nn.Linear(3 * 66 * 200, 2))
    with pytest.raises(ExplainError, match="no Conv2d layers"):
        Explainer(mlp, CONFIG, "vbp")
    Explainer(mlp, CONFIG, "occlusion")                           # occlusion needs no conv layers


def test_benchmark_gallery_with_saliency_adds_a_row_of_maps(tmp_path):
    torch.manual_seed(0)
    model = PilotNet()
    with torch.no_grad():
        model.fc[-1].bias.copy_(torch.tensor([0.8, 0.3]))        # steers hard right: leaves its lane in seconds
    ckpt = save_checkpoint(tmp_path / "best.pt", model, make_meta(model, CONFIG.to_dict(), "test", 1, 0.1,
                                                                  frame_shape=[88, 200, 3], backend="highway",
                                                                  view="dashcam"))
    config = EvalConfig.from_preset("quick", seconds=4.0, progress=False)
    heights = {}
    for saliency in (None, "vbp"):
        job = {"driver": "pilotnet", "spec": model_spec(ckpt), "level": "cruise", "view": "dashcam",
               "scenario": {**level_scenario("cruise", config.vehicles_count, config.seconds), "vehicles_count": 4},
               "seeds": LEVELS["cruise"].seeds(1), "config": config, "gallery": str(tmp_path / str(saliency)),
               "saliency": saliency}
        m = run_job(job)
        assert m["gallery"], "the car should have left its lane"
        with Image.open(tmp_path / str(saliency) / m["gallery"][0]["image"]) as im:
            heights[saliency] = im.size[1]
    assert heights[None] == 22 + 2 * 88 and heights["vbp"] == 22 + 2 * 2 * 88     # banner, controls row, maps row


# ---------------------------------------------------------------- notebook 06's exercise checks

def test_exercise_checks_right_and_wrong(expert_frames, capsys):
    maps = visual_backprop(PilotNet(), torch.zeros(1, 3, 66, 200)).maps
    assert pilotnet_map_sizes() == [m.shape[1:] for m in maps]
    assert check_vbp_map_sizes(pilotnet_map_sizes())
    assert not check_vbp_map_sizes([(33, 100)] * 5) and "(n - k) // s + 1" in capsys.readouterr().out
    assert not check_vbp_map_sizes(None)

    classes = expert_frames.class_maps[0]
    seen = crop_class_map(classes, *CONFIG.crop_box(classes.shape)[:2])
    assert check_sky_share(float((seen == dashcam.SKY).mean()), classes, CONFIG)
    assert not check_sky_share(float((classes == dashcam.SKY).mean()), classes, CONFIG)
    assert "crop the class map" in capsys.readouterr().out
    assert not check_sky_share("lots", classes, CONFIG)

    torch.manual_seed(3)
    model, x = PilotNet().eval(), torch.randn(3, 3, 66, 200)
    clone = copy.deepcopy(model)                                    # what the learner does
    torch.manual_seed(0)
    for m in clone.fc.modules():
        if hasattr(m, "reset_parameters"):
            m.reset_parameters()
    vbp, cam = (rank_correlation(saliency(model, x, m), saliency(clone, x, m)) for m in ("vbp", "gradcam"))
    assert vbp == pytest.approx(1.0) and cam < 0.99
    capsys.readouterr()
    assert check_head_randomisation(vbp, cam, model, x) and f"{cam:.2f}" in capsys.readouterr().out
    misses = [(1.0, 0.0), (0.7, cam), (vbp, 1.0)] if abs(cam) > 0.05 else [(0.7, cam), (vbp, 1.0)]
    for answer in misses:                                           # (1, 0) no longer passes unrun
        assert not check_head_randomisation(*answer, model, x)
        assert f"{cam:.2f}" not in capsys.readouterr().out
    assert not check_head_randomisation(None, None, model, x)

    shares = class_shares(np.ones((4, 2, 2)), np.array([[[dashcam.ROAD, dashcam.VEHICLE]] * 2] * 4, np.uint8),
                          np.array(["lane_center", "lane_center", "braking", "braking"]))
    by_method = {"gradcam": shares, "occlusion": shares}             # equal enrichment: a difference of 0
    assert check_braking_vehicles((0.0, 0.0), by_method) and not check_braking_vehicles((1.0, 0.0), by_method)
    assert "off" in capsys.readouterr().out
    assert not check_braking_vehicles("yes", by_method) and not check_braking_vehicles(True, {})
