import urllib.error

import pytest
import torch

from e2e_course import cli
from e2e_course.learn.models import vgg19_features
from e2e_course.learn.weights import (
    RandomInitWarning,
    WeightsError,
    WeightsMissing,
    cache_path,
    fetch_weights,
    load_vgg19_weights,
)


@pytest.fixture(scope="module")
def imagenet_like():
    """A torchvision-layout VGG-19 state_dict (random values), as a stand-in for the real file."""
    torch.manual_seed(1)
    state = {f"features.{k}": v for k, v in vgg19_features().state_dict().items()}
    state["classifier.6.bias"] = torch.zeros(1000)
    return state


@pytest.fixture
def torch_home(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch_home"))
    return tmp_path / "torch_home"


def _equal(features, state):
    return all(torch.equal(v, state[f"features.{k}"]) for k, v in features.state_dict().items())


def test_cache_path_follows_torch_home(torch_home):
    assert cache_path() == torch_home / "hub" / "checkpoints" / "vgg19-dcbb9e9d.pth"


def test_load_from_torchvision_cache(torch_home, imagenet_like):
    path = cache_path()
    path.parent.mkdir(parents=True)
    torch.save(imagenet_like, path)
    features = vgg19_features()
    info = load_vgg19_weights(features)
    assert info.source == "torchvision-cache" and info.pretrained and info.path == str(path)
    assert info.identity.startswith("vgg19:sha256:")
    assert _equal(features, imagenet_like)


def test_load_from_explicit_file(tmp_path, torch_home, imagenet_like):
    path = tmp_path / "my_vgg.pth"
    torch.save(imagenet_like, path)
    features = vgg19_features()
    info = load_vgg19_weights(features, path)
    assert info.source == "file" and _equal(features, imagenet_like)
    # a features-only dict (keys without the "features." prefix) loads too
    torch.save({k[9:]: v for k, v in imagenet_like.items() if k.startswith("features.")}, tmp_path / "f.pth")
    assert load_vgg19_weights(vgg19_features(), tmp_path / "f.pth").pretrained


def test_bad_weight_files(tmp_path, imagenet_like):
    wrong_keys = {"conv1.weight": torch.zeros(3)}
    torch.save(wrong_keys, tmp_path / "keys.pth")
    with pytest.raises(WeightsError, match="keys.pth: not VGG-19 conv weights; missing keys features.0.bias"):
        load_vgg19_weights(vgg19_features(), tmp_path / "keys.pth")
    wrong_shape = dict(imagenet_like)
    wrong_shape["features.0.weight"] = torch.zeros(64, 1, 3, 3)
    torch.save(wrong_shape, tmp_path / "shape.pth")
    with pytest.raises(WeightsError, match=r"features.0.weight has shape \(64, 1, 3, 3\), VGG-19 needs \(64, 3, 3, 3\)"):
        load_vgg19_weights(vgg19_features(), tmp_path / "shape.pth")
    (tmp_path / "junk.pth").write_bytes(b"junk")
    with pytest.raises(WeightsError, match="junk.pth: cannot read weights"):
        load_vgg19_weights(vgg19_features(), tmp_path / "junk.pth")
    with pytest.raises(WeightsError, match="not found"):
        load_vgg19_weights(vgg19_features(), tmp_path / "absent.pth")


def test_missing_weights_fail_unless_random_init_is_asked_for(torch_home):
    with pytest.raises(WeightsMissing, match="fetch-weights.*--allow-random-init"):
        load_vgg19_weights(vgg19_features())
    a, b = vgg19_features(), vgg19_features()
    with pytest.warns(RandomInitWarning, match="RANDOM VGG-19"):
        info = load_vgg19_weights(a, allow_random_init=True, seed=3)
    with pytest.warns(RandomInitWarning):
        load_vgg19_weights(b, allow_random_init=True, seed=3)
    assert info.identity == "vgg19:random-init:seed=3" and not info.pretrained
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))


def test_fetch_without_network_is_a_clear_error(tmp_path, torch_home, monkeypatch, capsys):
    def offline(*a, **k):
        raise urllib.error.URLError("Name or service not known")
    monkeypatch.setattr(torch.hub, "urlopen", offline)
    with pytest.raises(WeightsMissing, match="cannot download .*vgg19-dcbb9e9d.pth .*no network"):
        fetch_weights()
    assert not cache_path().exists()
    assert cli.main(["fetch-weights", "--no-progress"]) == 2
    assert "fetch-weights: error: cannot download" in capsys.readouterr().err


def test_fetch_checks_the_hash_through_torch_hub(tmp_path, monkeypatch):
    import email.message
    import io

    class Response(io.BytesIO):
        def info(self):
            m = email.message.Message()
            m["Content-Length"] = "5"
            return m
    monkeypatch.setattr(torch.hub, "urlopen", lambda *a, **k: Response(b"hello"))
    with pytest.raises(WeightsError, match="invalid hash value.*nothing was kept"):
        fetch_weights(tmp_path / "w.pth", progress=False)
    assert list(tmp_path.iterdir()) == []
