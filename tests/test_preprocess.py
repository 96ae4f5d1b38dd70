import cv2
import numpy as np
import pytest
import torch

from e2e_course.data.preprocess import (
    PreprocessConfig,
    PreprocessError,
    default_config,
    preprocess,
    preprocess_batch,
    to_display,
)

RNG = np.random.default_rng(0)
FRAME = RNG.integers(0, 256, (66, 232, 3), dtype=np.uint8)


def test_shape_dtype_and_range():
    x = preprocess(FRAME, default_config(FRAME.shape, "heading"))
    assert x.shape == (3, 66, 200) and x.dtype == torch.float32
    assert x.min() >= -1.0 and x.max() <= 1.0
    # extremes map to the ends of the range in Y
    c = default_config(FRAME.shape, "heading")
    white = preprocess(np.full((66, 232, 3), 255, np.uint8), c)
    black = preprocess(np.zeros((66, 232, 3), np.uint8), c)
    assert white[0].eq(1.0).all() and black[0].eq(-1.0).all()
    assert black[1:].abs().max() < 0.01     # U, V of grey sit at 128 -> ~0


def test_topdown_default_crop_is_columns_32_to_232():
    c = default_config((66, 232, 3), "heading")
    assert c.crop_box((66, 232)) == (0, 66, 32, 232)
    ref = cv2.cvtColor(np.ascontiguousarray(FRAME[:, 32:]), cv2.COLOR_RGB2YUV).astype(np.float32) / 127.5 - 1
    np.testing.assert_allclose(preprocess(FRAME, c).numpy(), ref.transpose(2, 0, 1), atol=1e-6)


def test_gta_default_drops_sky_and_resizes():
    c = default_config((720, 1280, 3), "screen")
    assert c.crop_box((720, 1280)) == (288, 720, 0, 1280)
    frame = np.zeros((720, 1280, 3), np.uint8)
    frame[:288] = 255                      # bright sky is cropped away
    x = preprocess(frame, c)
    assert x.shape == (3, 66, 200) and x[0].max() == -1.0


def test_single_frame_and_batch_agree():
    c = default_config(FRAME.shape, "heading")
    frames = RNG.integers(0, 256, (5, 66, 232, 3), dtype=np.uint8)
    batch = preprocess_batch(frames, c)
    assert batch.shape == (5, 3, 66, 200)
    for i in range(5):
        assert torch.equal(batch[i], preprocess(frames[i], c))


def test_imagenet_colour():
    c = PreprocessConfig(left=32, colour="rgb_imagenet")
    x = preprocess(FRAME, c)
    expect = (FRAME[:, 32:, 0].astype(np.float32) / 255 - 0.485) / 0.229
    np.testing.assert_allclose(x[0].numpy(), expect, atol=1e-5)
    np.testing.assert_allclose(to_display(x, c)[..., 0], FRAME[:, 32:, 0], atol=1e-3)


def test_config_round_trip_and_validation():
    c = default_config(FRAME.shape, "heading")
    assert PreprocessConfig.from_dict(c.to_dict()) == c
    with pytest.raises(PreprocessError, match="unknown field"):
        PreprocessConfig.from_dict({**c.to_dict(), "gamma": 2})
    with pytest.raises(PreprocessError, match="colour"):
        PreprocessConfig.from_dict({**c.to_dict(), "colour": "hsv"})
    with pytest.raises(PreprocessError, match="left"):
        PreprocessConfig(left=-3)


def test_bad_inputs():
    with pytest.raises(PreprocessError, match="top/bottom/left/right"):
        preprocess(FRAME, PreprocessConfig(left=240))
    with pytest.raises(PreprocessError, match="top/bottom/left/right"):
        preprocess(FRAME, PreprocessConfig(bottom=100))
    with pytest.raises(PreprocessError, match="uint8"):
        preprocess(FRAME.astype(np.float32), default_config(FRAME.shape, "heading"))
    with pytest.raises(PreprocessError, match="shape"):
        preprocess(FRAME[..., 0], default_config(FRAME.shape, "heading"))


def test_dashcam_default_crop_removes_the_sky_and_keeps_200x66():
    from e2e_course.sim.camera import Camera
    c = default_config((88, 200, 3), "dashcam")
    cam = Camera()
    assert c.crop_box((88, 200)) == (22, 88, 0, 200)
    assert c.top < cam.horizon_row < c.top + 8          # the crop starts a few rows above the horizon
    frame = np.zeros((88, 200, 3), np.uint8)
    frame[:22] = 255                                     # bright sky is cropped away
    x = preprocess(frame, c)
    assert x.shape == (3, 66, 200) and x[0].max() == -1.0
