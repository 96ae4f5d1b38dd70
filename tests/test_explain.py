"""Saliency maps with known answers (e2e_course.explain.methods, notebook 06)."""
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from e2e_course.explain.methods import (
    METHODS,
    RANDOMIZATION_THRESHOLD,
    ExplainError,
    conv_stack,
    crop_class_map,
    deconvolve,
    format_class_shares,
    grad_cam,
    gradcam_layer,
    map_grid,
    input_sensitivity,
    occlusion,
    overlay,
    randomization_check,
    randomized_copy,
    rank_correlation,
    saliency,
    saliency_by_class,
    visual_backprop,
)
from e2e_course.learn.models import INPUT_SHAPE, PilotNet, VGG19Transfer

pytestmark = pytest.mark.usefixtures("one_thread")


def ones_conv(stride=1, padding=0, kernel=3):
    conv = nn.Conv2d(1, 1, kernel, stride=stride, padding=padding)
    with torch.no_grad():
        conv.weight.fill_(1.0)
        conv.bias.zero_()
    return conv


class Stack(nn.Module):
    """A model whose conv stack is ``.features``; the head just averages it."""

    def __init__(self, *layers):
        super().__init__()
        self.features = nn.Sequential(*layers)

    def forward(self, x):
        f = self.features(x).mean((2, 3))
        return torch.cat([f[:, :1], f[:, -1:]], 1)


def one_pixel(h, w, row, col):
    x = torch.zeros(1, 1, h, w)
    x[0, 0, row, col] = 1.0
    return x


# ---------------------------------------------------------------- VisualBackProp: known answers

def test_vbp_two_ones_convs_known_map():
    # 7x7 input, one lit pixel at (3, 3), two 3x3 all-ones convs + ReLU. Per axis: conv1 lights
    # [0,1,1,1,0], conv2 gives [2,3,2]; deconvolved [2,5,7,5,2] x [0,1,1,1,0] = [0,5,7,5,0];
    # deconvolved to the input [0,5,12,17,12,5,0]. Everything is separable: the map is v v^T.
    model = Stack(ones_conv(), nn.ReLU(), ones_conv(), nn.ReLU())
    r = visual_backprop(model, one_pixel(7, 7, 3, 3))
    v = np.array([0, 5, 12, 17, 12, 5, 0]) / 17
    np.testing.assert_allclose(r.saliency[0], np.outer(v, v), atol=1e-6)
    assert np.unravel_index(r.saliency[0].argmax(), (7, 7)) == (3, 3)
    assert r.layers == ["features.1", "features.3"]
    np.testing.assert_allclose(r.maps[1][0], np.outer([2, 3, 2], [2, 3, 2]))      # conv2's average
    np.testing.assert_allclose(r.masks[0][0], np.outer([0, 5, 7, 5, 0], [0, 5, 7, 5, 0]) / 49, atol=1e-6)


def test_vbp_stride_two_restores_the_rows_the_floor_dropped():
    # 3x3 stride 2 on 8 -> 3 outputs over inputs 0-2, 2-4, 4-6; input 7 is never seen.
    # A pixel at 4 lights outputs 1 and 2: deconvolved [0,0,1,1,2,1,1,0] / 2 (length 8 exactly).
    model = Stack(ones_conv(stride=2), nn.ReLU())
    r = visual_backprop(model, one_pixel(8, 8, 4, 4))
    v = np.array([0, 0, 1, 1, 2, 1, 1, 0]) / 2
    np.testing.assert_allclose(r.saliency[0], np.outer(v, v), atol=1e-6)


def test_vbp_padded_stride_two_reaches_the_last_row():
    # 3x3 stride 2 padding 1 on 8 -> 4 outputs over inputs -1..1, 1..3, 3..5, 5..7: output_padding
    # must give the last row back with its value (zero-padding would drop the pixel at 7).
    model = Stack(ones_conv(stride=2, padding=1), nn.ReLU())
    r = visual_backprop(model, one_pixel(8, 8, 7, 7))
    v = np.array([0, 0, 0, 0, 0, 1, 1, 1.0])
    np.testing.assert_allclose(r.saliency[0], np.outer(v, v), atol=1e-6)


class SamePaddingConv(nn.Conv2d):
    """TensorFlow "same": the conv pads itself in forward (padding attribute 0), odd pixel after."""

    def forward(self, x):
        total = max((-(-x.shape[-1] // self.stride[1]) - 1) * self.stride[1] + self.kernel_size[1] - x.shape[-1], 0)
        x = F.pad(x, (total // 2, total - total // 2) * 2)
        return F.conv2d(x, self.weight, self.bias, self.stride)


def test_vbp_conv_padding_inside_forward_is_cropped_centred():
    # 7 -> 4 outputs, padded 1 before and 1 after: output 3 reads inputs 5, 6 (and the pad).
    conv = SamePaddingConv(1, 1, 3, stride=2)
    with torch.no_grad():
        conv.weight.fill_(1.0)
        conv.bias.zero_()
    model = Stack(conv, nn.ReLU())
    r = visual_backprop(model, one_pixel(7, 7, 6, 6))
    v = np.array([0, 0, 0, 0, 0, 1, 1.0])
    np.testing.assert_allclose(r.saliency[0], np.outer(v, v), atol=1e-6)
    v = np.array([1, 1, 0, 0, 0, 0, 0.0])
    np.testing.assert_allclose(visual_backprop(model, one_pixel(7, 7, 0, 0)).saliency[0], np.outer(v, v), atol=1e-6)


def test_deconvolve_max_pool_doubles_and_keeps_the_odd_row():
    pool = nn.MaxPool2d(2)
    mask = torch.tensor([[[1.0, 0.0], [0.0, 2.0]]])
    up = deconvolve(mask, pool, (5, 5))                  # 5 -> 2 by the pool: row/col 4 unseen
    expected = np.kron([[1, 0], [0, 2]], np.ones((2, 2)))
    np.testing.assert_allclose(up[0, :4, :4].numpy(), expected)
    assert up.shape == (1, 5, 5) and up[0, 4].abs().sum() == 0 and up[0, :, 4].abs().sum() == 0


def test_vbp_vgg_like_stack_peaks_at_the_lit_pixel():
    model = Stack(ones_conv(padding=1), nn.ReLU(), nn.MaxPool2d(2), ones_conv(padding=1), nn.ReLU())
    r = visual_backprop(model, one_pixel(9, 11, 4, 6))
    assert r.saliency.shape == (1, 9, 11)
    assert np.unravel_index(r.saliency[0].argmax(), (9, 11)) == (4, 6)
    assert [m.shape[1:] for m in r.maps] == [(9, 11), (4, 5)]


def test_vbp_all_zero_map_stays_zero():
    dead = nn.Conv2d(3, 4, 3)
    with torch.no_grad():
        dead.weight.zero_()
        dead.bias.fill_(-1.0)                           # ReLU turns everything off
    s = saliency(Stack(dead, nn.ReLU()), torch.randn(2, 3, 10, 12))
    assert s.shape == (2, 10, 12) and np.isfinite(s).all() and (s == 0).all()


# ---------------------------------------------------------------- the course models and a generic stack

def check_maps(maps, n, hw=INPUT_SHAPE[1:]):
    assert maps.shape == (n, *hw) and maps.dtype == np.float32
    assert np.isfinite(maps).all() and maps.min() >= 0 and maps.max() <= 1


def test_pilotnet_all_methods_shapes_and_range():
    torch.manual_seed(0)
    model = PilotNet()                                   # ELU: negative activations too
    x = torch.randn(2, *INPUT_SHAPE)
    r = visual_backprop(model, x)
    check_maps(r.saliency, 2)
    assert r.layers == ["conv.1", "conv.3", "conv.5", "conv.7", "conv.9"]
    assert [m.shape[1:] for m in r.maps] == [(31, 98), (14, 47), (5, 22), (3, 20), (1, 18)]
    assert [m.shape for m in r.masks] == [m.shape for m in r.maps]
    assert gradcam_layer(model, x) is model.conv[5]          # 5x22: the deepest map at least MIN_MAP_ROWS tall
    assert gradcam_layer(model, x, min_rows=1) is model.conv[9]
    assert map_grid(model, x, "gradcam") == (5, 22) and map_grid(model, x, "gradcam", layers=["conv.9"]) == (1, 18)
    assert map_grid(model, x, "occlusion") == (10, 19) and map_grid(model, x, "vbp") == (31, 98)
    for method in METHODS:
        check_maps(saliency(model, x, method), 2)


def test_saliency_leaves_train_mode_and_batchnorm_statistics_alone():
    model = PilotNet().train()
    before = model.norm.running_mean.clone()
    for method in METHODS:
        saliency(model, torch.randn(1, *INPUT_SHAPE) + 5, method)
    assert model.training and model.norm.training
    assert torch.equal(model.norm.running_mean, before)


@pytest.fixture(scope="module")
def vgg():
    torch.manual_seed(0)
    return VGG19Transfer()                               # random weights: shapes only


def test_vgg19_conv_stack_vbp_and_gradcam(vgg):
    x = torch.randn(1, *INPUT_SHAPE)
    flags = [m.training for m in vgg.modules()]
    r = visual_backprop(vgg, x)
    check_maps(r.saliency, 1)
    assert len(r.layers) == 16 and r.layers[0] == "features.1" and r.layers[-1] == "features.35"
    assert [m.shape[1:] for m in r.maps][::4] == [(66, 200), (16, 50), (8, 25), (4, 12)]
    assert gradcam_layer(vgg, x) is vgg.features[26]         # the last ReLU at 8x25 (the 4x12 maps are too short)
    assert gradcam_layer(vgg, x, min_rows=4) is vgg.features[35]
    check_maps(grad_cam(vgg, x, output=1), 1)
    assert [m.training for m in vgg.modules()] == flags   # each module's mode as it was


class SqueezeExcite(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.reduce, self.act, self.expand, self.gate = nn.Conv2d(c, 2, 1), nn.ReLU(), nn.Conv2d(2, c, 1), nn.Sigmoid()

    def forward(self, x):
        return x * self.gate(self.expand(self.act(self.reduce(self.pool(x)))))


class TinyMobileNet(nn.Module):
    """Depthwise/pointwise convs, BatchNorm, ReLU6, a squeeze-excite branch and a residual."""

    def __init__(self):
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(3, 8, 3, stride=2, padding=1), nn.BatchNorm2d(8), nn.ReLU6())
        self.block = nn.Sequential(nn.Conv2d(8, 8, 3, padding=1, groups=8), nn.BatchNorm2d(8), nn.ReLU6(),
                                   SqueezeExcite(8), nn.Conv2d(8, 8, 1), nn.BatchNorm2d(8))
        self.down = nn.Sequential(nn.Conv2d(8, 8, 3, stride=2, padding=1, groups=8), nn.BatchNorm2d(8), nn.ReLU6(),
                                  nn.Conv2d(8, 16, 1), nn.BatchNorm2d(16), nn.ReLU6())
        self.head = nn.Linear(16, 2)

    def forward(self, x):
        f = self.stem(x)
        f = f + self.block(f)
        return self.head(self.down(f).mean((2, 3)))


def test_generic_stack_skips_the_squeeze_excite_branch():
    model = TinyMobileNet()
    x = torch.randn(2, *INPUT_SHAPE)
    r = visual_backprop(model, x)                        # no .features/.conv: the model's own convs
    check_maps(r.saliency, 2)
    assert r.layers == ["stem.2", "block.2", "block.5", "down.2", "down.5"]
    assert [m.shape[1:] for m in r.maps] == [(33, 100)] * 3 + [(17, 50)] * 2
    assert gradcam_layer(model, x) is model.down[5]
    for method in METHODS:
        check_maps(saliency(model, x, method), 2)


def test_layers_override_by_name_or_module():
    model = TinyMobileNet()
    x = torch.randn(1, *INPUT_SHAPE)
    by_name = visual_backprop(model, x, layers=["stem.2", "down.5"])
    by_module = visual_backprop(model, x, layers=[model.stem[2], model.down[5]])
    assert by_name.layers == ["stem.2", "down.5"]
    np.testing.assert_array_equal(by_name.saliency, by_module.saliency)
    check_maps(saliency(model, x, "gradcam", layers=["block.2"]), 1)
    reversed_order = visual_backprop(model, x, layers=["down.5", "stem.2"])   # taken in the order they run
    assert reversed_order.layers == ["stem.2", "down.5"]
    with pytest.raises(ExplainError, match="never grow"):                    # the 1x1 squeeze-excite map
        visual_backprop(model, x, layers=["block.3.act", "block.5"])
    with pytest.raises(ExplainError, match="not a submodule"):
        visual_backprop(model, x, layers=["nope"])


# ---------------------------------------------------------------- Grad-CAM and occlusion: which region

class TwoColourNet(nn.Module):
    """Steering = mean red, throttle = mean blue (through a 3x3 conv that passes the centre pixel)."""

    def __init__(self):
        super().__init__()
        conv = nn.Conv2d(3, 2, 3, padding=1)
        with torch.no_grad():
            conv.weight.zero_()
            conv.bias.zero_()
            conv.weight[0, 0, 1, 1] = 1.0               # channel 0 sees red
            conv.weight[1, 2, 1, 1] = 1.0               # channel 1 sees blue
        self.features = nn.Sequential(conv, nn.ReLU())

    def forward(self, x):
        return self.features(x).mean((2, 3))


RED = (slice(24, 36), slice(30, 50))
BLUE = (slice(30, 42), slice(140, 160))


def red_left_blue_right():
    x = torch.zeros(1, *INPUT_SHAPE)
    x[0, 0][RED] = 1.0
    x[0, 2][BLUE] = 1.0
    return x


def inside(maps, region):
    mask = np.zeros(INPUT_SHAPE[1:], bool)
    mask[region] = True
    return mask[np.unravel_index(maps[0].argmax(), INPUT_SHAPE[1:])]


def test_gradcam_steering_and_throttle_look_at_their_own_regions():
    model, x = TwoColourNet(), red_left_blue_right()
    steer = grad_cam(model, x, output=0, sign="positive")
    throttle = grad_cam(model, x, output=1, sign="positive")
    assert inside(steer, RED) and inside(throttle, BLUE)
    assert steer[0][BLUE].max() == 0 and throttle[0][RED].max() == 0
    assert rank_correlation(steer, throttle) < 0.2
    # "negative" asks for evidence to lower the output: there is none, the map stays zero
    assert (grad_cam(model, x, output=0, sign="negative") == 0).all()


def test_occlusion_finds_the_region_that_matters():
    model, x = TwoColourNet(), red_left_blue_right()
    steer, throttle = occlusion(model, x, output=0), occlusion(model, x, output=1)
    check_maps(steer, 1)
    assert inside(steer, RED) and inside(throttle, BLUE)
    assert steer[0][:, 100:].max() == 0                  # greying the right half never moves steering
    assert steer[0][RED].mean() > 0.5


# ---------------------------------------------------------------- sanity checks on a trained net

BAR_H, BAR_W = 16, 48


def bar_images(rng, positions, distractors):
    """Noise with a red bar (steering = its position) and a blue bar (a distractor)."""
    x = torch.from_numpy(rng.normal(0, 0.3, (len(positions), 3, BAR_H, BAR_W)).astype(np.float32))
    for i, (p, d) in enumerate(zip(positions, distractors)):
        x[i, 0, :, p - 1:p + 2] += 2.0
        x[i, 2, :, d - 1:d + 2] += 2.0
    y = np.stack([(positions - BAR_W / 2) / (BAR_W / 2), np.full(len(positions), 0.5)], 1)
    return x, torch.from_numpy(y.astype(np.float32))


class BarNet(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv = nn.Sequential(nn.Conv2d(3, 8, 5, stride=2), nn.ReLU(), nn.Conv2d(8, 16, 3), nn.ReLU())
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(16 * 4 * 20, 32), nn.ReLU(), nn.Linear(32, 2))

    def forward(self, x):
        return self.fc(self.conv(x))


@pytest.fixture(scope="module")
def bar_net():
    """BarNet trained 200 steps (~3 s on one thread) to read the red bar's position."""
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    net = BarNet()
    opt = torch.optim.Adam(net.parameters(), 3e-3)
    for _ in range(200):
        x, y = bar_images(rng, rng.integers(4, BAR_W - 4, 32), rng.integers(4, BAR_W - 4, 32))
        loss = nn.functional.mse_loss(net(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    rng = np.random.default_rng(100)
    positions = np.concatenate([rng.integers(4, BAR_W // 2 - 6, 8), rng.integers(BAR_W // 2 + 6, BAR_W - 4, 8)])
    distractors = rng.integers(4, BAR_W - 4, 16)
    x, y = bar_images(np.random.default_rng(101), positions, distractors)
    with torch.no_grad():
        assert nn.functional.mse_loss(net(x)[:, 0], y[:, 0]) < 0.01
    return net, x, positions, distractors


def columns(maps, centres):
    profile = maps.sum(1)
    return np.array([profile[i, c - 1:c + 2].sum() for i, c in enumerate(centres)])


def test_trained_net_vbp_and_occlusion_concentrate_on_the_bar(bar_net):
    net, x, positions, distractors = bar_net
    vbp = saliency(net, x, "vbp")
    assert (np.abs(vbp.sum(1).argmax(1) - positions) <= 2).all()
    assert (columns(vbp, positions) > 2 * columns(vbp, distractors)).mean() >= 0.8
    occ = saliency(net, x, "occlusion", window=(BAR_H, 4), stride=(BAR_H, 2))
    assert (np.abs(occ.sum(1).argmax(1) - positions) <= 2).all()


def test_randomization_check_gradcam_and_occlusion_pass_vbp_does_not(bar_net):
    net, x, _, _ = bar_net
    cam = randomization_check(net, x, "gradcam")
    assert cam.correlation < RANDOMIZATION_THRESHOLD and cam.passed and "passes" in cam.verdict
    assert randomization_check(net, x, "occlusion", window=(BAR_H, 4), stride=(BAR_H, 2)).passed
    # VisualBackProp multiplies activations: a re-initialised net still lights the bright bars
    # the same way, so its maps rank pixels much like the trained net's (notebook 06 shows it)
    vbp = randomization_check(net, x, "vbp")
    assert not vbp.passed and vbp.correlation > 0.7 and "fails" in vbp.verdict


def test_input_sensitivity_moving_the_bar_vs_the_distractor(bar_net):
    net, x, positions, distractors = bar_net
    rng = np.random.default_rng(101)
    moved = np.where(positions < BAR_W // 2, positions + 12, positions - 12)
    base, _ = bar_images(rng, positions, distractors)
    relevant, _ = bar_images(np.random.default_rng(101), moved, distractors)
    irrelevant, _ = bar_images(np.random.default_rng(101), positions, (distractors + 12 - 4) % (BAR_W - 8) + 4)
    np.testing.assert_array_equal(base.numpy(), x.numpy())
    for method in METHODS:
        r = input_sensitivity(net, x, relevant, irrelevant, method)
        assert r.passed and r.output_change_relevant > 5 * r.output_change_irrelevant


def test_randomized_copy_is_independent_and_keeps_the_global_rng():
    model = PilotNet()
    state = torch.random.get_rng_state()
    clone = randomized_copy(model, seed=3)
    assert torch.equal(torch.random.get_rng_state(), state)
    assert not torch.equal(clone.conv[0].weight, model.conv[0].weight)
    assert torch.equal(randomized_copy(model, seed=3).conv[0].weight, clone.conv[0].weight)


def test_rank_correlation_known_values():
    a = np.arange(12, dtype=np.float32).reshape(1, 3, 4)
    assert rank_correlation(a, a ** 2) == pytest.approx(1.0)
    assert rank_correlation(a, -a) == pytest.approx(-1.0)
    assert rank_correlation(a, np.zeros_like(a)) == 0.0   # a constant map ranks nothing
    # ties share their mean rank: ranks (0, 1.5, 1.5, 3) vs (0, 1, 2, 3) -> 4.5 / sqrt(4.5 * 5)
    tied = np.array([[[1.0, 2.0], [2.0, 3.0]]])
    assert rank_correlation(tied, np.arange(4.0).reshape(1, 2, 2)) == pytest.approx(4.5 / np.sqrt(22.5))


# ---------------------------------------------------------------- saliency by class

SKY, ROAD, MARKING = 0, 1, 2
NAMES = ["sky", "road", "marking"]


def test_saliency_by_class_known_shares():
    classes = np.full((4, 5), ROAD)
    classes[0] = SKY                                     # 5 of 20 pixels
    classes[3, 2] = MARKING                              # 1 of 20 pixels: 5 %
    sal = np.full((4, 5), 0.03)
    sal[3, 2] = 0.38                                     # 0.38 of a total 0.95: 40 %
    shares = saliency_by_class(sal, classes, NAMES)
    assert shares["marking"].saliency == pytest.approx(0.40) and shares["marking"].pixels == pytest.approx(0.05)
    assert shares["sky"].saliency == pytest.approx(0.15 / 0.95) and shares["sky"].pixels == pytest.approx(0.25)
    assert sum(s.saliency for s in shares.values()) == pytest.approx(1.0)
    assert sum(s.pixels for s in shares.values()) == pytest.approx(1.0)
    assert str(shares["marking"]) == "marking: 40% of the saliency, 5% of the pixels"
    assert shares["marking"].enrichment == pytest.approx(8.0)
    assert format_class_shares(shares).splitlines()[1].startswith("road")


def test_saliency_by_class_weighs_frames_equally_and_skips_empty_maps():
    classes = np.array([[[SKY, ROAD]]] * 3)              # 3 frames of 1x2
    maps = np.array([[[10.0, 0.0]], [[0.0, 1.0]], [[0.0, 0.0]]])
    shares = saliency_by_class(maps, classes, {SKY: "sky", ROAD: "road"})
    assert shares["sky"].saliency == pytest.approx(0.5) and shares["road"].saliency == pytest.approx(0.5)


def test_saliency_by_class_errors():
    with pytest.raises(ExplainError, match=r"codes \[7\]"):
        saliency_by_class(np.ones((2, 2)), np.full((2, 2), 7), NAMES)
    with pytest.raises(ExplainError, match="crop_class_map"):
        saliency_by_class(np.ones((2, 2)), np.zeros((3, 2), int), NAMES)


def test_crop_class_map_nearest_at_pixel_centres():
    full = np.arange(140 * 400, dtype=np.int32).reshape(140, 400) % 251
    out = crop_class_map(full, top=8, out_height=66, out_width=200)      # 132x400 -> 66x200: exactly 2x
    assert out.shape == (66, 200) and out.dtype == np.int32
    np.testing.assert_array_equal(out, full[8:][1::2, 1::2])
    same = crop_class_map(full[:66, :200])
    np.testing.assert_array_equal(same, full[:66, :200])
    batch = crop_class_map(np.stack([full, full]), top=8)
    assert batch.shape == (2, 66, 200)
    gta = np.zeros((720, 1280), np.uint8)
    gta[288:] = ROAD
    assert (crop_class_map(gta, top=288) == ROAD).all()   # the sky is cropped away
    with pytest.raises(ExplainError, match="does not fit"):
        crop_class_map(full, top=200)
    with pytest.raises(ExplainError, match="integer"):
        crop_class_map(full.astype(np.float32))


# ---------------------------------------------------------------- overlay

def test_overlay_colours_and_resizes():
    frame = np.full((66, 200, 3), 100, np.uint8)
    hot = np.zeros((33, 100), np.float32)
    hot[:, 50:] = 1.0
    img = overlay(frame, hot, alpha=1.0)
    assert img.shape == frame.shape and img.dtype == np.uint8
    left, right = img[30, 10].astype(int), img[30, 190].astype(int)
    assert left[2] > left[0] and right[0] > right[2]      # RGB: cold is blue, hot is red
    np.testing.assert_array_equal(overlay(frame, hot, alpha=0.0), frame)
    with pytest.raises(ExplainError, match="uint8 RGB"):
        overlay(frame.astype(np.float32), hot)
    with pytest.raises(ExplainError, match=r"one \(H, W\) map"):
        overlay(frame, hot[None])


# ---------------------------------------------------------------- bad requests

def test_unknown_method_lists_the_known_ones():
    with pytest.raises(ExplainError, match="expected one of vbp, gradcam, occlusion") as err:
        saliency(PilotNet(), torch.zeros(1, *INPUT_SHAPE), method="lime")
    assert isinstance(err.value, ValueError)


def test_model_without_conv_layers():
    mlp = nn.Sequential(nn.Flatten(), nn.Linear(3 * 66 * 200, 2))
    x = torch.zeros(1, *INPUT_SHAPE)
    for method in ("vbp", "gradcam"):
        with pytest.raises(ExplainError, match="no Conv2d layers"):
            saliency(mlp, x, method)
    with pytest.raises(ExplainError, match="no Conv2d"):
        conv_stack(mlp)
    check_maps(saliency(mlp, x, "occlusion"), 1)          # occlusion needs no conv layers


def test_wrong_inputs():
    model = PilotNet()
    with pytest.raises(ExplainError, match=r"x\[None\]"):
        saliency(model, torch.zeros(*INPUT_SHAPE))
    with pytest.raises(ExplainError, match=r"expects \(3, 66, 200\)"):
        saliency(model, torch.zeros(1, 3, 64, 200))
    with pytest.raises(ExplainError, match="float"):
        saliency(model, torch.zeros(1, *INPUT_SHAPE, dtype=torch.uint8))
    with pytest.raises(ExplainError, match="channels"):
        saliency(TinyMobileNet(), torch.zeros(1, 1, 66, 200))
    with pytest.raises(ExplainError, match="output must be 0"):
        saliency(model, torch.zeros(1, *INPUT_SHAPE), "gradcam", output=2)
    with pytest.raises(ExplainError, match="sign"):
        saliency(model, torch.zeros(1, *INPUT_SHAPE), "gradcam", sign="up")
    with pytest.raises(ExplainError, match="stride <= window"):
        occlusion(model, torch.zeros(1, *INPUT_SHAPE), window=(4, 4), stride=(8, 8))
