"""Recovery by view synthesis (models.recovery): the return-to-path label, the synthesised view,
and the training samples that use them."""

import math

import numpy as np
import pytest

from models import recovery
from models.dataset import WindowDataset, load_recordings, segments
from recordings.logs.driving_log import read_driving_log
from recordings.logs.path import path_of, recorded_path
from tests.conftest import SAMPLE


@pytest.fixture(scope="module")
def sample_path():
    log = read_driving_log(SAMPLE)
    return log, recorded_path(log.frames)


def test_zero_deviation_gives_the_recorded_label_and_frame(sample_path):
    log, path = sample_path
    for i in (0, 40, 100):
        assert recovery.return_steering(path, log.frames[i].steering, i, 0.0, 0.0) == log.frames[i].steering
    frame = np.full((160, 320, 3), 90, np.uint8)
    assert recovery.synthesised_view(frame, 0.0, 0.0) is frame


@pytest.mark.parametrize("offset, heading", [(1.0, 0.0), (0.0, math.radians(5)), (1.5, math.radians(10))])
def test_the_label_steers_back_toward_the_path(sample_path, offset, heading):
    """Left of the path or turned left: steer right (positive), and the mirror image steers left."""
    log, path = sample_path
    i = 60
    s = log.frames[i].steering
    left = recovery.return_steering(path, s, i, offset, heading)
    right = recovery.return_steering(path, s, i, -offset, -heading)
    assert left > s > right
    assert -1.0 <= right < left <= 1.0


def test_the_label_returns_the_car_within_the_lookahead(sample_path):
    """Driven with the label's curvature from 1 m left, the car reaches the path's lookahead point."""
    from recordings.logs.path import curvature

    log, path = sample_path
    i = 30
    label = recovery.return_steering(path, 0.0, i, 1.0, 0.0)  # against a straight reference (label 0)
    k = float(curvature(label)) - float(curvature(0.0))
    ahead = max(recovery.MIN_LOOKAHEAD_M, float(path.speed[i]) * recovery.RETURN_S)
    # the arc from (0, 1) heading along the path, of curvature k, reaches lateral 0 near `ahead`
    x = np.linspace(0, ahead, 200)
    y = 1.0 + k * x * x / 2
    assert k < 0 and abs(y[-1]) < 0.35


def test_the_view_moves_the_road_and_fills_what_no_camera_saw():
    img = np.zeros((160, 320, 3), np.uint8)
    img[:, 150:170] = 255  # a white stripe down the middle of the ground
    moved = recovery.synthesised_view(img.copy(), 1.0, 0.0)
    row = 130
    assert np.argmax(moved[row, :, 0]) > 175  # the camera moved left: the stripe moved right
    turned = recovery.synthesised_view(img.copy(), 0.0, math.radians(10), rows=(55, 139))
    band = turned[40, :20]  # above the band and at the side: filled, one flat colour per row
    assert np.ptp(band, axis=0).max() == 0


def test_a_band_from_above_the_horizon_is_turned_as_the_recorded_world_turns_it():
    img = np.random.default_rng(0).integers(0, 256, (160, 320, 3), dtype=np.uint8)
    turn = math.radians(8)
    world = recovery.synthesised_view(img, 0.5, turn)  # the whole frame: the sky rows by the turn alone
    band = recovery.synthesised_view(img, 0.5, turn, rows=(35, 140), sky=True)
    ground = recovery.synthesised_view(img, 0.5, turn, rows=(35, 140))
    mid = (slice(40, 58), slice(120, 200))  # above the horizon (row 59.5), away from the unseen side
    assert np.array_equal(band[mid], world[mid])
    assert np.abs(ground[mid].astype(int) - world[mid]).mean() > 20  # as ground, those rows are garbage
    assert np.array_equal(band[70:135], ground[70:135])  # below the horizon the same ground warp


def test_recovery_samples_in_the_training_data():
    rec = load_recordings([SAMPLE], ("center", "left", "right"))[0]
    segs = segments(rec, 0, len(rec))
    plain = WindowDataset(segs, 1, augment_p=0.0)
    rec_ds = WindowDataset(segs, 1, augment_p=1.0, seed=1, recovery=True)
    x0, y0, _ = plain[50]
    labels = np.array([float(rec_ds[i][1][0]) for i in range(0, 140, 7)])
    recorded = np.array([float(plain[i][1][0]) for i in range(0, 140, 7)])
    assert rec_ds[50][0].shape == x0.shape and rec_ds[50][0].dtype == x0.dtype
    assert not np.allclose(labels, recorded) and np.all(np.abs(labels) <= 1.0)
    # corrections within the range a 1.5 m, 10 degree deviation asks for, and none from a fixed +-0.2 rule
    assert np.abs(labels - recorded).max() < 1.0
    assert not np.any(np.isclose(np.abs(labels - recorded), 0.2, atol=1e-6))
    with pytest.raises(ValueError, match="frame mode"):
        WindowDataset(segs, 4, recovery=True)
    path = path_of(rec.t, rec.speed_mph, rec.steering)
    assert path.s[-1] > 30.0


def test_a_slower_return_speed_corrects_harder_and_zero_deviation_still_gives_the_label(sample_path):
    """The labels return to the path in RETURN_S at the speed given: at bidil-drive's 9 mph the lookahead is
    shorter than at the public drivers' 27 mph, so the same offset asks for more steering, on the same side."""
    from recordings.logs.path import row_times

    log, _ = sample_path  # driven at 9 mph; the same rows as a 27 mph driver's
    path = path_of(row_times(log.frames), np.array([27.0 for _ in log.frames]), np.array([f.steering for f in log.frames]))
    i = 60
    s = log.frames[i].steering
    recorded = recovery.return_steering(path, s, i, 1.0, 0.0)
    slow = recovery.return_steering(path, s, i, 1.0, 0.0, return_mph=9.0)
    assert slow - s > 2 * (recorded - s) > 0
    assert recovery.return_steering(path, s, i, 0.0, 0.0, return_mph=9.0) == s


def test_the_training_data_uses_the_return_speed_given():
    import dataclasses

    from models import augment

    rec = load_recordings([SAMPLE], ("center", "left", "right"))[0]
    rec = dataclasses.replace(rec, speed_mph=np.full_like(rec.speed_mph, 27.0))  # a 27 mph driver's rows
    segs = segments(rec, 0, len(rec))
    recorded = WindowDataset(segs, 1, augment_p=1.0, seed=1, recovery=True)
    slow = WindowDataset(segs, 1, augment_p=1.0, seed=1, recovery=True, recovery_mph=9.0)
    corrections = []
    for i in range(0, 140, 7):  # the same draws (seed, epoch, index): the same deviation and flip
        sign = -1.0 if augment.draw(np.random.default_rng((1, 0, i)), 1.0, tuple(rec.cameras)).flip else 1.0
        s = float(rec.steering[recorded.windows[i][1]])
        corrections.append((sign * float(recorded[i][1][0]) - s, sign * float(slow[i][1][0]) - s))
    c = np.array(corrections)
    moved = np.abs(c[:, 0]) > 1e-4
    assert moved.sum() >= 5
    # an offset's correction grows as 1/lookahead^2, a heading's as 1/lookahead: mixed, they need not grow together
    assert np.abs(c[moved, 1]).mean() > 2 * np.abs(c[moved, 0]).mean()


def test_the_heading_range_is_the_one_given():
    rng = np.random.default_rng(0)
    wide = np.degrees([recovery.draw_deviation(rng, 20.0)[1] for _ in range(400)])
    narrow = np.degrees([recovery.draw_deviation(rng)[1] for _ in range(400)])
    assert np.abs(narrow).max() <= recovery.HEADING_DEG < np.abs(wide).max() <= 20.0
