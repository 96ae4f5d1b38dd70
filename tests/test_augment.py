import numpy as np
import pytest

from e2e_course.data.augment import Augmenter, darken, flip, lateral_axis, shadow, shift
from e2e_course.controls import Controls

FRAME = np.random.default_rng(0).integers(0, 256, (66, 232, 3), dtype=np.uint8)
LABEL = np.array([40.0, 25.0], np.float32)


def test_flip_negates_steering_keeps_throttle():
    out, c = flip(FRAME, LABEL)
    assert np.array_equal(c, [-40.0, 25.0])
    assert np.array_equal(out, FRAME[::-1])                  # highway: the car's left/right is rows
    out, c = flip(FRAME, Controls(-70, -30), axis=1)         # forward camera: columns
    assert c == Controls(70, -30) and np.array_equal(out, FRAME[:, ::-1])
    twice, c2 = flip(*flip(FRAME, LABEL))
    assert np.array_equal(twice, FRAME) and np.array_equal(c2, LABEL)


def test_darken_scales_pixels_keeps_labels():
    out, c = darken(FRAME, LABEL, 0.5)
    assert out.dtype == np.uint8 and out.shape == FRAME.shape
    assert np.array_equal(out, (FRAME * 0.5).astype(np.uint8))
    assert c is LABEL
    with pytest.raises(ValueError, match="factor"):
        darken(FRAME, LABEL, -1)


def test_shift_corrects_steering_per_pixel():
    out, c = shift(FRAME, LABEL, pixels=5, steer_per_px=0.5)
    assert np.array_equal(c, [42.5, 25.0])
    assert np.array_equal(out[5:], FRAME[:-5])               # moved towards the car's right (down)
    _, c = shift(FRAME, Controls(99, 0), pixels=10, steer_per_px=1.0, axis=1)
    assert c == Controls(100, 0)                              # saturates at full lock
    out, _ = shift(FRAME, LABEL, pixels=-3, axis=1)
    assert np.array_equal(out[:, :-3], FRAME[:, 3:])


def test_shadow_darkens_part_keeps_labels():
    out, c = shadow(FRAME, LABEL, np.random.default_rng(1), strength=0.5)
    assert c is LABEL and (out <= FRAME).all() and (out < FRAME).any()


def test_augmenter_is_seeded_and_label_consistent():
    aug = Augmenter(p_flip=0.5, p_darken=0.5, p_shift=0.0)
    a = [aug(FRAME, LABEL, np.random.default_rng(s)) for s in range(20)]
    b = [aug(FRAME, LABEL, np.random.default_rng(s)) for s in range(20)]
    assert all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) for x, y in zip(a, b))
    for out, c in a:   # without shift the only label change is the flip's sign
        assert abs(c[0]) == 40.0 and c[1] == 25.0
    flips = Augmenter(p_flip=0.5, p_darken=0.0)
    seen = set()
    for s in range(20):
        out, c = flips(FRAME, LABEL, np.random.default_rng(s))
        flipped = bool(c[0] < 0)
        assert np.array_equal(out, FRAME[::-1] if flipped else FRAME)
        seen.add(flipped)
    assert seen == {True, False}
    with pytest.raises(ValueError, match="p_flip"):
        Augmenter(p_flip=2)
    assert Augmenter.for_view("screen").axis == 1 and Augmenter.for_view("dashcam").axis == 1
    assert lateral_axis("heading") == 0 and lateral_axis("world") == 0


def test_bad_controls_shape():
    with pytest.raises(ValueError, match=r"\(2,\)"):
        flip(FRAME, np.zeros(3))
