import numpy as np
import pytest

from models.augment import Augmentation, cast_mask, draw, draw_light


def frame():
    f = np.zeros((160, 320, 3), dtype=np.uint8)
    f[:, :160] = 200  # bright left half
    return f


def test_flip_mirrors_and_negates():
    a = Augmentation(flip=True)
    out = a.apply(frame())
    assert out[:, 200:].mean() > 150 and out[:, :100].mean() < 10
    assert a.steering(0.3) == pytest.approx(-0.3)


def test_cameras_shift_and_their_steering():
    assert Augmentation(camera="left").steering(0.0) == pytest.approx(0.2)
    assert Augmentation(camera="right").steering(0.1) == pytest.approx(-0.1)
    a = Augmentation(shift_x=10.0, shift_y=-5.0)
    assert a.steering(0.0) == pytest.approx(0.02)
    out = a.apply(frame())
    assert out[:, 165:170].mean() > 150  # the bright half moved 10 px right


def test_brightness_and_shadow_stay_in_range():
    out = Augmentation(brightness=1.5).apply(frame())
    assert out.max() == 255 and out.dtype == np.uint8
    dark = Augmentation(shadow=(0.0, 1.0, 0.0, 0.5)).apply(np.full((160, 320, 3), 100, np.uint8))
    assert set(np.unique(dark)) == {50, 100}


def test_draws_are_seeded_and_respect_p():
    a = [draw(np.random.default_rng(7), 0.6, ("center", "left", "right")) for _ in range(2)]
    assert a[0] == a[1]
    rng = np.random.default_rng(0)
    draws = [draw(rng, 0.6) for _ in range(2000)]
    frac = np.mean([d != Augmentation() for d in draws])
    assert 0.55 < frac < 0.65
    assert all(d.camera == "center" for d in draws)  # no side cameras offered, none chosen
    assert all(d == Augmentation() for d in (draw(rng, 0.0) for _ in range(100)))
    shifts = [d.shift_x for d in draws if d != Augmentation()]
    assert -50 <= min(shifts) < -45 and 45 < max(shifts) <= 50


def test_a_brightness_shift_is_drawn_last_and_shifts_as_the_perturbation_does():
    from models.perturb import parse_perturbation

    cameras = ("center", "left", "right")
    plain = [draw(np.random.default_rng(s), 1.0, cameras) for s in range(50)]
    shifted = [draw(np.random.default_rng(s), 1.0, cameras, brightness_shift=0.2) for s in range(50)]
    assert all(p.brightness_shift == 0.0 for p in plain)
    assert all(s == Augmentation(**{**vars(p), "brightness_shift": s.brightness_shift}) for p, s in zip(plain, shifted))
    shifts = [s.brightness_shift for s in shifted]
    assert -0.2 <= min(shifts) < -0.1 and 0.1 < max(shifts) <= 0.2  # both ways, within the range
    img = np.random.default_rng(0).integers(0, 256, (160, 320, 3), dtype=np.uint8)
    ours = Augmentation(brightness_shift=-0.3).apply(img).astype(int)
    theirs = parse_perturbation("brightness:-0.3").apply(img, np.random.default_rng(0)).astype(int)
    assert np.abs(ours - theirs).max() <= 1 and (ours == 0).mean() > 0.25  # a dark third clipped to black


def test_a_colour_gain_is_drawn_last_and_scales_each_channel_on_its_own():
    cameras = ("center", "left", "right")
    plain = [draw(np.random.default_rng(s), 1.0, cameras, brightness_shift=0.2) for s in range(50)]
    coloured = [draw(np.random.default_rng(s), 1.0, cameras, brightness_shift=0.2, colour_gain=0.3) for s in range(50)]
    assert all(p.channel_gains is None for p in plain)
    assert all(c == Augmentation(**{**vars(p), "channel_gains": c.channel_gains}) for p, c in zip(plain, coloured))
    gains = np.array([c.channel_gains for c in coloured])
    assert gains.min() >= 0.7 and gains.max() <= 1.3 and gains.min() < 0.8 and gains.max() > 1.2
    assert np.abs(np.corrcoef(gains.T) - np.eye(3)).max() < 0.5  # the channels drawn apart
    grey = np.full((160, 320, 3), 100, np.uint8)
    out = Augmentation(channel_gains=(0.8, 1.0, 1.25)).apply(grey)
    assert out[..., 0].max() == out[..., 0].min() == 80 and (out[..., 1] == 100).all() and (out[..., 2] == 125).all()
    assert draw(np.random.default_rng(0), 0.0, cameras, colour_gain=0.3) == Augmentation()  # p still decides


def test_a_cast_shadow_is_drawn_last_and_darkens_blobs_bluish():
    cameras = ("center", "left", "right")
    plain = [draw(np.random.default_rng(s), 1.0, cameras, colour_gain=0.3) for s in range(200)]
    cast = [draw(np.random.default_rng(s), 1.0, cameras, colour_gain=0.3, cast_shadow=0.5) for s in range(200)]
    assert all(p.cast_shadow is None for p in plain)
    for p, c in zip(plain, cast):  # every other draw as it was; a cast shadow replaces the half plane
        assert c == (p if c.cast_shadow is None else Augmentation(**{**vars(p), "shadow": None,
                                                                      "cast_shadow": c.cast_shadow}))
    drawn = [c.cast_shadow for c in cast if c.cast_shadow is not None]
    assert 70 < len(drawn) < 130  # about half of the shadows
    assert draw_light(np.random.default_rng(0), cast_shadow=0.0).cast_shadow is None
    seed, coverage, r, g, b = drawn[0]
    mask = cast_mask(160, 320, seed, coverage)
    assert abs(mask.mean() - coverage) < 0.01 and (mask == cast_mask(160, 320, seed, coverage)).all()
    assert 0 < mask[:, :160].mean() + mask[:, 160:].mean() and mask.mean() < 1  # a blob, not the frame
    grey = np.full((160, 320, 3), 160, np.uint8)
    out = Augmentation(cast_shadow=drawn[0]).apply(grey).astype(int)
    assert (out[mask == 0] == 160).all()
    shade = out[mask == 1]
    assert (shade[:, 0] < 0.61 * 160).all() and (shade[:, 2] >= shade[:, 0]).all()  # dark, blue kept more
    gains = np.array([d[2:] for d in drawn])
    assert gains[:, 0].min() >= 0.25 and gains[:, 0].max() <= 0.6 and (gains[:, 2] >= gains[:, 0]).all()
    assert (np.array([d[1] for d in drawn]) >= 0.1).all()


def reference_apply(a: Augmentation, img: np.ndarray) -> np.ndarray:
    """The recipe written plainly, in float32, one frame at a time (the oracle for the fast path)."""
    import cv2

    img = img[:, ::-1] if a.flip else img
    h, w = img.shape[:2]
    if a.shift_x or a.shift_y:
        m = np.float32([[1, 0, a.shift_x], [0, 1, a.shift_y]])
        img = cv2.warpAffine(np.ascontiguousarray(img), m, (w, h), borderMode=cv2.BORDER_REPLICATE)
    img = img.astype(np.float32)
    if a.channel_gains is not None:
        img = img * np.float32(a.channel_gains)
    if a.shadow is not None:
        x1, x2, side, dark = a.shadow
        ys, xs = np.mgrid[0:h, 0:w]
        left_of_line = (xs - x1 * w) * h - (x2 * w - x1 * w) * ys < 0
        img[left_of_line if side < 0.5 else ~left_of_line] *= dark
    if a.cast_shadow is not None:
        seed, coverage, *gains = a.cast_shadow
        img[cast_mask(h, w, seed, coverage) == 1] *= np.float32(gains)
    img = img * np.float32(a.brightness) + np.float32(255 * a.brightness_shift)
    return np.clip(img, 0, 255).astype(np.uint8)


def test_window_path_equals_the_plain_recipe_bit_for_bit():
    rng = np.random.default_rng(1)
    for i in range(40):
        a = draw(rng, 1.0, ("center",), brightness_shift=0.3 if i % 2 else 0.0, colour_gain=0.3 if i % 3 else 0.0,
                 cast_shadow=0.5 if i % 5 else 0.0)
        if i % 4 == 0:
            a = Augmentation(flip=a.flip, brightness=a.brightness, channel_gains=a.channel_gains,
                             cast_shadow=a.cast_shadow)  # no half-plane shadow, no shift
        # channel-first storage seen through a transposed view, as comma.ai frames are
        window = rng.integers(0, 256, (3, 3, 160, 320), dtype=np.uint8).transpose(0, 2, 3, 1)
        expected = np.stack([reference_apply(a, f) for f in window])
        np.testing.assert_array_equal(a.apply(window), expected)
        np.testing.assert_array_equal(a.apply(window[1]), expected[1])
