"""The recorded world (bidil-replay --closed-loop): the sanity checks of a closed-loop replay of
real camera logs, the warp's signs and the calibrated geometry."""

import json
import math

import cv2
import numpy as np
import pytest
import torch

from models.checkpoint import load_model, save_model
from recordings.driver import drive
from recordings.worlds.recorded.geometry import (UDACITY_CAMERA, CameraGeometry, calibrate, calibration_data, side_error,
                                        warp)
from recordings.worlds.recorded.world import RecordedWorld
from tests.conftest import ROOT, SAMPLE, UDACITY, need, run_cli

# bidil-sim's renderer (recordings/worlds/synthetic/render.py), which made the sample: its geometry is known
RENDERER = CameraGeometry(focal_px=260.0, horizon_row=62.0, height_m=1.3, side_offset_m=1.2, principal_row=62.0)
SIDE_ERROR_LIMIT = 6.0  # blurred grey levels, the README's figure (5.5) plus a margin


def human(obs):
    return obs.info["recorded_steering"], 0.0


def zero(obs):
    return 0.0, 0.0


def test_human_steering_gives_full_autonomy_and_the_recorded_frames():
    world = RecordedWorld.from_dir(SAMPLE)
    sent = []

    def control(obs):
        sent.append(obs.jpeg)
        return human(obs)

    drive(world, control)
    s = world.summary()
    assert s["autonomy_pct"] == 100.0 and s["interventions"] == 0 and s["max_abs_offset_m"] == 0.0
    assert sent == [f.center.read_bytes() for f in world.todo]  # zero deviation: the recorded frames
    img = cv2.imread(str(world.todo[0].center))
    same, valid = warp(img, UDACITY_CAMERA)
    assert np.array_equal(same, img) and valid.all()


@pytest.mark.parametrize("source", ["sample", "lake_curves"])
def test_a_constant_zero_policy_gets_interventions_on_curves(source):
    log = SAMPLE if source == "sample" else need(UDACITY / source)
    world = drive(RecordedWorld.from_dir(log), zero)
    s = world.summary()
    assert s["interventions"] >= 3 and s["autonomy_pct"] < 0
    hits = [r for r in world.rows if r.intervention]
    assert all(abs(r.offset_m) > 1.0 or abs(r.heading_deg) > 30.0 for r in hits)
    after = [world.rows[r.frame + 1] for r in hits if r.frame + 1 < len(world.rows)]
    assert all(r.view_offset_m == 0.0 and r.view_heading_deg == 0.0 for r in after)  # back on the recorded pose


def test_warp_signs():
    """A camera turned left sees the far scene move right by f tan(angle); a camera moved left
    sees the near road move right, and the horizon stays."""
    img = cv2.imread(str(SAMPLE / "IMG" / sorted(p.name for p in (SAMPLE / "IMG").glob("center_*"))[40]))
    g = UDACITY_CAMERA

    def shift(a, b, rows):
        (dx, _), _ = cv2.phaseCorrelate(np.float32(cv2.cvtColor(a[rows], cv2.COLOR_BGR2GRAY)),
                                        np.float32(cv2.cvtColor(b[rows], cv2.COLOR_BGR2GRAY)))
        return dx

    turned, _ = warp(img, g, heading_rad=math.radians(10))
    assert shift(img, turned, slice(10, 50)) == pytest.approx(g.focal_px * math.tan(math.radians(10)), abs=3)
    moved, _ = warp(img, g, offset_m=0.5)
    assert shift(img, moved, slice(110, 130)) > 5 and abs(shift(img, moved, slice(0, 50))) < 0.5


def test_calibration_recovers_the_renderers_geometry():
    pairs, steps = calibration_data([SAMPLE], frames=12)
    start = RENDERER.replace(horizon_row=56.0, height_m=2.0, side_offset_m=2.0)  # focal length given
    fitted = calibrate(pairs, steps, start)
    assert fitted.horizon_row == pytest.approx(62.0, abs=1.0)
    assert fitted.side_offset_m / fitted.height_m == pytest.approx(1.2 / 1.3, abs=0.05)
    assert fitted.height_m == pytest.approx(1.3, rel=0.12)


def test_warp_reproduces_the_left_and_right_cameras_on_lake_frames():
    need(UDACITY / "lake_curves")
    pairs, _ = calibration_data([UDACITY / "lake_curves", UDACITY / "lake_recover"], frames=12)
    warped = side_error(pairs, UDACITY_CAMERA)
    unwarped = side_error(pairs, UDACITY_CAMERA, warped=False)
    assert warped <= SIDE_ERROR_LIMIT and warped < 0.4 * unwarped, (warped, unwarped)


@pytest.fixture(scope="module")
def wrong_way_model(tmp_path_factory):
    """The shipped cnn with its output negated: it steers the wrong way."""
    net, rec = load_model(ROOT / "models" / "pretrained" / "cnn.pt")
    with torch.no_grad():
        net.head[-1].weight.neg_()
        net.head[-1].bias.neg_()
    return save_model(tmp_path_factory.mktemp("wrong") / "wrong.pt", net, preprocess=rec["preprocess"],
                      time_unit=rec["time_unit"], nominal_dt_s=rec["nominal_dt_s"])


@pytest.mark.parametrize("source", ["sample", "lake_curves"])
def test_bidil_replay_closed_loop_through_the_server(tmp_path, wrong_way_model, source):
    log = SAMPLE if source == "sample" else need(UDACITY / source)
    zero_policy = drive(RecordedWorld.from_dir(log), zero).summary()
    r = run_cli("bidil-replay", str(log), "--closed-loop", "--model", str(wrong_way_model),
                "--report", str(tmp_path / "rep"), timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s == json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert s["frames"] == len(RecordedWorld.from_dir(log).todo) and s["protocol_errors"] == 0
    # the wrong way fails: more interventions than not steering at all
    assert s["interventions"] > zero_policy["interventions"] and s["autonomy_pct"] < zero_policy["autonomy_pct"]
    rows = (tmp_path / "rep" / "report.csv").read_text().splitlines()
    assert len(rows) == s["frames"] + 1 and sum(",True" in row for row in rows) == s["interventions"]
    for png, shape in (("offset.png", (360, 1000)), ("frames.png", (320, 960))):
        img = cv2.imread(str(tmp_path / "rep" / png))
        assert img is not None and img.shape[:2] == shape and img.std() > 10


def test_closed_loop_bad_input_exit_codes(tmp_path):
    r = run_cli("bidil-replay", str(tmp_path), "--closed-loop", "--url", "ws://127.0.0.1:9")
    assert r.returncode == 2 and "driving_log.csv" in r.stderr
    r = run_cli("bidil-replay", str(SAMPLE), "--closed-loop", "--url", "ws://127.0.0.1:9",
                "--report", str(tmp_path / "r"))
    assert r.returncode == 1 and json.loads(r.stdout.strip().splitlines()[-1])["protocol_errors"] == 1
