"""Offline metrics on hand-made arrays with known answers; seeded perturbations; bidil-eval
prints both."""

import numpy as np
import pytest

from models import metrics
from models.perturb import Perturbation, parse_perturbation
from tests.conftest import SAMPLE, run_cli


def test_metrics_known_answers():
    truth = np.array([0.0, 0.5, -0.5, 0.2, 0.0])
    pred = np.array([0.0, 0.54, -0.3, 0.25, 0.1])
    assert metrics.mse(pred, truth) == pytest.approx((0.04 ** 2 + 0.2 ** 2 + 0.05 ** 2 + 0.1 ** 2) / 5)
    assert metrics.mae(pred, truth) == pytest.approx((0.04 + 0.2 + 0.05 + 0.1) / 5)
    # errors over 10% of |truth|: 0.04 <= 0.05 no; 0.2 > 0.05 yes; 0.05 > 0.02 yes; 0.1 > 0 yes; 0 > 0 no
    assert metrics.thresholded_relative_error(pred, truth) == pytest.approx(3 / 5)
    # classes (band 0.04): truth S R L R S, pred S R L R R -> 4 of 5
    assert list(metrics.steering_class(truth)) == [0, 1, -1, 1, 0]
    assert metrics.quantised_accuracy(pred, truth) == pytest.approx(4 / 5)
    assert metrics.skill(np.zeros(5), truth) == 0.0 and metrics.skill(truth, truth) == 1.0
    assert metrics.skill(pred, truth) == pytest.approx(1 - metrics.mse(pred, truth) / np.mean(truth ** 2))
    assert np.isnan(metrics.skill(pred, np.zeros(5)))  # no signal to explain


def test_band_edges_and_tre_alpha():
    s = np.array([-0.05, -0.04, 0.0, 0.04, 0.05])
    assert list(metrics.steering_class(s)) == [-1, 0, 0, 0, 1]
    truth, pred = np.array([1.0, 1.0]), np.array([1.05, 1.2])
    assert metrics.thresholded_relative_error(pred, truth, alpha=0.1) == 0.5
    assert metrics.thresholded_relative_error(pred, truth, alpha=0.3) == 0.0


def test_gaussian_noise_has_the_stated_variance_and_is_seeded():
    grey = np.full((160, 320, 3), 128, np.uint8)
    p = parse_perturbation("gaussian:0.01")
    a = p.apply(grey, np.random.default_rng(5))
    b = p.apply(grey, np.random.default_rng(5))
    c = p.apply(grey, np.random.default_rng(6))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    x = a.astype(np.float64) / 255  # std 0.1 around 0.5: clipping is negligible
    assert x.var() == pytest.approx(0.01, rel=0.03) and x.mean() == pytest.approx(128 / 255, abs=0.002)
    heavy = parse_perturbation("gaussian:0.3").apply(grey, np.random.default_rng(0))
    assert heavy.min() == 0 and heavy.max() == 255  # clipped to [0, 1]


def test_brightness_and_blur():
    rng = np.random.default_rng(0)
    img = rng.integers(60, 200, (160, 320, 3), dtype=np.uint8)
    darker = Perturbation("brightness", -0.2).apply(img, rng)
    assert np.abs(darker.astype(int) - (img.astype(int) - 51)).max() <= 1
    blurred = parse_perturbation("blur:2").apply(img, rng)
    assert blurred.std() < 0.5 * img.std() and abs(blurred.mean() - img.mean()) < 1.0
    assert np.array_equal(Perturbation("blur", 0).apply(img, rng), img)


def test_gamma_and_jpeg_perturbations():
    rng = np.random.default_rng(0)
    img = rng.integers(60, 200, (160, 320, 3), dtype=np.uint8)
    dark = parse_perturbation("gamma:2").apply(img, rng)
    assert dark.mean() < img.mean() - 20 and (dark <= img).all()  # x ** 2 on [0, 1]: every pixel darker or equal
    assert np.abs(parse_perturbation("gamma:1").apply(img, rng).astype(int) - img).max() <= 1
    low = parse_perturbation("jpeg:20").apply(img, rng)
    high = parse_perturbation("jpeg:95").apply(img, rng)
    assert low.shape == img.shape and low.dtype == np.uint8
    assert np.abs(low.astype(int) - img).mean() > np.abs(high.astype(int) - img).mean() + 5  # quality 20 loses more


@pytest.mark.parametrize("bad", ["gaussian", "noise:0.1", "gaussian:-1", "blur:x", "brightness:nan", "gamma:0",
                                 "jpeg:0", "jpeg:101"])
def test_bad_perturbations_are_refused(bad):
    with pytest.raises(ValueError, match="--perturb takes|non-negative|positive|quality"):
        parse_perturbation(bad)


def test_pooled_rows_weigh_every_frame_alike():
    from models.evaluate import POOLED, ZERO, Result, table_rows

    a = Result("m", "a", np.array([0.1, 0.2]), np.array([0.0, 0.0]))
    b = Result("m", "b", np.array([0.3, 0.0, 0.0, 0.0]), np.array([0.0, 0.1, 0.1, 0.1]))
    za, zb = (Result(ZERO, r.log, np.zeros_like(r.truth), r.truth) for r in (a, b))
    rows = table_rows([za, a, zb, b])
    pooled = {r["model"]: r for r in rows if r["log"] == POOLED}
    assert pooled["m"]["frames"] == 6
    assert pooled["m"]["mse"] == pytest.approx((0.01 + 0.04 + 0.09 + 0.03) / 6)
    assert pooled["m"]["skill"] == pytest.approx(1 - pooled["m"]["mse"] / (0.03 / 6))


def test_bidil_eval_prints_the_metrics_and_perturbations(tiny_model, tmp_path):
    r = run_cli("bidil-eval", str(tiny_model), "--log", str(SAMPLE), "--perturb", "gaussian:0.1", "blur:2",
                "--report", str(tmp_path / "rep"), timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [l for l in r.stdout.splitlines() if l.startswith("| ")]
    assert "TRE (alpha 0.1)" in lines[0] and "L/S/R acc (band 0.04)" in lines[0] and "perturb" in lines[0]
    perturbs = [l.split("|")[3].strip() for l in lines[1:]]
    assert perturbs == ["none", "none", "gaussian:0.1", "blur:2"]  # always-0, then the model clean and perturbed
    import csv

    rows = list(csv.DictReader(open(tmp_path / "rep" / "eval.csv")))
    clean, noisy = rows[1], rows[2]
    assert float(clean["mse"]) != float(noisy["mse"])  # the noise reached the model
    assert 0 <= float(noisy["tre"]) <= 1 and 0 <= float(noisy["quantised_acc"]) <= 1
    again = run_cli("bidil-eval", str(tiny_model), "--log", str(SAMPLE), "--perturb", "gaussian:0.1", timeout=300)
    assert [l for l in again.stdout.splitlines() if "gaussian" in l] == [lines[3]]  # seeded: the same figures
    bad = run_cli("bidil-eval", str(tiny_model), "--log", str(SAMPLE), "--perturb", "fog:1")
    assert not any("pooled" in l for l in lines)  # one log: nothing to pool
    assert bad.returncode == 2 and "--perturb takes" in bad.stderr


def test_reset_every_cuts_the_drive_and_reset_every_frame_is_state_reset(tmp_path):
    import torch

    from models.checkpoint import save_model
    from models.dataset import load_recordings, segments
    from models.evaluate import cut_every, evaluate
    from models.nets import DriveNet

    (rec,) = load_recordings([SAMPLE])
    segs = segments(rec, 0, len(rec))
    cut = cut_every(segs, 16)
    assert sum(map(len, cut)) == sum(map(len, segs)) and max(map(len, cut)) == 16
    assert cut_every(segs, 0) == segs
    torch.manual_seed(0)
    # in frames, so that a one-frame segment and a reset step both see dt 1 (in seconds the first
    # frame of a segment gets the nominal period, a reset step the real elapsed time)
    model = save_model(tmp_path / "stateful.pt", DriveNet("cnn_ncp").eval(), time_unit="frame")

    def predictions(**kw):
        return next(r for r in evaluate([model], [SAMPLE], part="val", **kw) if r.model == "stateful").predictions

    kept, every_frame = predictions(state="keep"), predictions(state="keep", reset_every=1)
    np.testing.assert_allclose(every_frame, predictions(state="reset"), atol=1e-6)
    assert not np.allclose(kept, every_frame, atol=1e-4)  # the state mattered, and the cut removed it


def test_the_share_of_sharp_steering_reproduced():
    import numpy as np

    from models.experiments.sharp_steering import sharp_share

    truth = np.array([0.0, 0.1, 0.8, -0.6, 0.5])
    r = sharp_share(np.array([0.0, 0.1, 0.4, -0.2, 0.3]), truth)  # the three sharp frames: 0.9 of 1.9 steered
    assert r["frames"] == 3 and r["share"] == pytest.approx(0.9 / 1.9, abs=1e-3) and r["max_abs"] == 0.4
    assert sharp_share(truth, truth)["share"] == 1.0
    assert sharp_share(np.zeros(5), truth)["share"] == 0.0
    assert sharp_share(np.zeros(2), np.array([0.1, -0.2]))["frames"] == 0
