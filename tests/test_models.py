import pytest
import torch

from e2e_course.learn.models import (
    INPUT_SHAPE,
    ModelError,
    PilotNet,
    VGG19Transfer,
    build_model,
    count_parameters,
    describe,
)

PILOTNET_PARAMS = 252_236        # conv 131,348 + FC 120,882 + input BatchNorm 6
VGG19_CONV_PARAMS = 20_024_384   # torchvision vgg19.features


def test_pilotnet_shapes_and_parameter_count():
    m = build_model("pilotnet")
    assert m(torch.zeros(4, *INPUT_SHAPE)).shape == (4, 2)
    assert count_parameters(m) == (PILOTNET_PARAMS, 0)
    assert "252,236 trainable" in describe(m)
    # the conv stack ends at 64 x 1 x 18 at 66x200, as in the 2016 paper
    assert m.conv(torch.zeros(1, *INPUT_SHAPE)).shape == (1, 64, 1, 18)


def test_pilotnet_options():
    m = build_model("pilotnet", activation="relu", dropout=0.5, normalize="none")
    assert isinstance(m.norm, torch.nn.Identity)
    assert any(isinstance(x, torch.nn.Dropout) for x in m.fc)
    assert count_parameters(m)[0] == PILOTNET_PARAMS - 6
    assert m.config == {"activation": "relu", "dropout": 0.5, "normalize": "none", "input_shape": [3, 66, 200]}
    with pytest.raises(ModelError, match="activation"):
        PilotNet(activation="tanhh")
    with pytest.raises(ModelError, match="dropout"):
        PilotNet(dropout=1.5)


def test_build_model_errors():
    with pytest.raises(ModelError, match="unknown model kind 'resnet'"):
        build_model("resnet")
    with pytest.raises(ModelError, match="bad settings for pilotnet"):
        build_model("pilotnet", layers=3)


@pytest.fixture(scope="module")
def vgg():
    torch.manual_seed(0)
    return VGG19Transfer(hidden=(32,))


def test_vgg_shapes_and_counts(vgg):
    assert vgg.feature_shape == (512, 2, 6)
    assert vgg(torch.zeros(2, *INPUT_SHAPE)).shape == (2, 2)
    trainable, frozen = count_parameters(vgg)
    assert frozen == VGG19_CONV_PARAMS
    assert trainable == 512 * 2 * 6 * 32 + 32 + 32 * 2 + 2
    # ImageNet keys load into this layout
    assert "0.weight" in vgg.features.state_dict() and "34.bias" in vgg.features.state_dict()


def test_vgg_frozen_layers_unchanged_after_a_step(vgg):
    before = {k: v.clone() for k, v in vgg.features.state_dict().items()}
    head_before = [p.clone() for p in vgg.head.parameters()]
    opt = torch.optim.Adam([p for p in vgg.parameters() if p.requires_grad], lr=1e-2)
    vgg.train()
    assert not vgg.features.training and vgg.head.training
    loss = ((vgg(torch.randn(2, *INPUT_SHAPE)) - 1) ** 2).mean()
    loss.backward()
    opt.step()
    for k, v in vgg.features.state_dict().items():
        assert torch.equal(v, before[k]), k
    assert all(p.grad is None for p in vgg.features.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(head_before, vgg.head.parameters()))
