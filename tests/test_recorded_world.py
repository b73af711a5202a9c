"""The recorded world (bidil-replay --closed-loop): the sanity checks of a closed-loop replay of
real camera logs, the warp's signs and the calibrated geometry."""

import csv
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from models.checkpoint import load_model, save_model
from recordings.driver import drive
from recordings.logs.camera import RENDERER_CAMERA, UDACITY_CAMERA, warp
from recordings.replay import main as replay_main
from recordings.worlds.recorded.geometry import calibrate, calibration_data, side_error
from recordings.worlds.recorded.road import Road
from recordings.worlds.recorded.world import RecordedWorld
from tests.conftest import ROOT, SAMPLE, UDACITY, need, run_cli, run_main

RENDERER = RENDERER_CAMERA  # bidil-sim's renderer made the sample: its geometry is known
SAMPLE_ROAD = Road(3.8)     # the sample's road as measured (tests/test_road.py)
SIDE_ERROR_LIMIT = 6.0  # blurred grey levels, the README's figure (5.5) plus a margin


def human(obs):
    return obs.info["recorded_steering"], 0.0


def zero(obs):
    return 0.0, 0.0


def sample_world(**kw) -> RecordedWorld:
    return RecordedWorld.from_dir(SAMPLE, geometry=RENDERER, road=SAMPLE_ROAD, **kw)


def test_human_steering_at_the_recorded_speed_gives_full_autonomy_and_the_recorded_frames():
    world = sample_world(speed_mode="recorded")
    sent = []

    def control(obs):
        sent.append(obs.jpeg)
        return human(obs)

    drive(world, control)
    s = world.summary()
    assert s["autonomy_pct"] == 100.0 and s["interventions"] == 0 and s["max_abs_offset_m"] < 1e-6
    assert s["speed_mode"] == "recorded" and s["interventions_path"] == 0
    assert sent == [f.center.read_bytes() for f in world.todo]  # zero deviation: the recorded frames
    img = cv2.imread(str(world.todo[0].center))
    same, valid = warp(img, UDACITY_CAMERA)
    assert np.array_equal(same, img) and valid.all()


def test_the_road_reaches_at_least_as_far_as_the_human_drove():
    """Where the centre-line estimate puts the human past the road's edge (here a road far too
    narrow for the drive), the human's own drive is still never charged; a car further out is."""
    world = RecordedWorld.from_dir(SAMPLE, geometry=RENDERER, road=Road(0.2), speed_mode="recorded")
    drive(world, human)
    s = world.summary()
    assert s["human_past_edge_pct"] > 20 and s["interventions"] == 0
    i = int(np.argmax(np.abs(world.centre)))
    c = float(world.centre[i])
    assert not world.off_road(c, c) and world.off_road(c + 0.1 * np.sign(c), c)
    assert world.off_road(-0.3 * np.sign(c), c) and not world.off_road(0.0, c)  # the other edge stays where it was


def test_the_cars_hood_is_never_warped_into_the_scene():
    """The Udacity cameras see the car's hood in their bottom rows; a warped view must neither
    move it onto the road nor lose it from where it is."""
    from recordings.logs.camera import rgba, warp_rgba

    img = cv2.imread(str(SAMPLE / "IMG" / sorted((SAMPLE / "IMG").iterdir())[0].name))[..., ::-1].copy()
    hood = int(UDACITY_CAMERA.hood_row)
    img[hood:] = (255, 0, 255)  # a hood no scene pixel has
    for offset, heading, forward in ((1.0, 0.0, 0.0), (0.0, 0.2, 0.0), (0.0, 0.0, 3.0)):
        out = warp_rgba(rgba(img, UDACITY_CAMERA), UDACITY_CAMERA, offset, heading, forward)
        seen = out[..., 3] == 255
        magenta = (out[..., 0] > 200) & (out[..., 1] < 60) & (out[..., 2] > 200)
        assert not (magenta & seen).any()
    world = RecordedWorld.from_dir(SAMPLE, geometry=UDACITY_CAMERA, road=SAMPLE_ROAD)
    view, *_ = world.view_at(10, 2.0, 0.8, 0.1)
    assert np.array_equal(view[hood:], world.image(10, "center")[hood:, :, :3])


def test_the_car_drives_at_the_speed_the_throttle_gives_it():
    """Telemetry carries the virtual car's speed; at a set speed below the recorded one the car
    needs more frames for the same path, and the recorded steering still follows it."""

    def pi(obs):  # a P controller holding 5 mph, with the human's steering
        return obs.info["recorded_steering"], max(-1.0, min(1.0, 0.3 * (5.0 - obs.speed_mph)))

    slow = drive(sample_world(), pi)
    s = slow.summary()
    assert s["speed_mode"] == "server" and s["interventions"] == 0 and s["max_abs_offset_m"] < 0.3
    assert slow.rows[0].speed_mph < 1.0  # from standstill, as the simulator starts
    assert 4.0 < np.mean([r.speed_mph for r in slow.rows[60:]]) < 6.0
    assert len(slow.rows) > 1.5 * len(slow.todo)  # the sample was driven at 9 mph
    assert s["distance_m"] == pytest.approx(slow.path.s[-1], abs=1.0)
    coast = drive(sample_world(frames=40), lambda obs: (0.0, 0.0))
    assert all(r.speed_mph == 0.0 for r in coast.rows)  # no throttle: the car stays where it is


def test_after_an_intervention_the_human_drives_the_6_s_it_is_charged():
    """A policy that always steers hard left fails at once; the human then drives 6 s (the car on
    the recorded path, nothing charged) before it may fail again: one charge per failure."""
    world = drive(sample_world(fps=15), lambda obs: (-1.0, max(-1.0, min(1.0, 0.3 * (9.0 - obs.speed_mph)))))
    s = world.summary()
    hits = [r.frame for r in world.rows if r.intervention]
    assert len(hits) >= 2 and all(b - a > 6.0 * 15 for a, b in zip(hits, hits[1:]))
    for a in hits:
        after = world.rows[a + 1:a + 1 + 90]
        assert all(r.human and abs(r.offset_m) < 1e-6 for r in after)
    assert s["human_s"] == pytest.approx(sum(r.human for r in world.rows) / 15, abs=1e-6)
    assert s["autonomy_pct"] < 100.0 and s["interventions"] == len(hits)


def test_fps_sets_the_simulated_frame_period():
    def pi(obs):
        return obs.info["recorded_steering"], max(-1.0, min(1.0, 0.3 * (9.0 - obs.speed_mph)))

    at15, at30 = drive(sample_world(fps=15), pi), drive(sample_world(fps=30), pi)
    assert at30.summary()["fps"] == 30 and at15.rows[1].time_s == pytest.approx(2 / 15, abs=1e-4)
    assert len(at30.rows) == pytest.approx(2 * len(at15.rows), rel=0.05)
    assert at30.summary()["elapsed_s"] == pytest.approx(at15.summary()["elapsed_s"], rel=0.05)
    with pytest.raises(ValueError, match="fps"):
        sample_world(fps=5)


def test_irregular_frames_come_whole_frame_periods_apart_and_carry_the_simulated_clock():
    def pi(obs):
        return obs.info["recorded_steering"], max(-1.0, min(1.0, 0.3 * (9.0 - obs.speed_mph)))

    sent = []

    def recording_pi(obs):
        sent.append(obs.sim_time_s)
        return pi(obs)

    world = drive(sample_world(fps=15, gaps=(2, 8), seed=3, frames=120), recording_pi)
    periods = np.diff([0.0] + [r.time_s for r in world.rows]) * 15
    whole = np.round(periods)
    assert np.allclose(periods, whole, atol=1e-2) and whole.min() >= 2 and whole.max() <= 8
    assert len(set(whole.astype(int))) >= 5  # the gaps vary
    assert sent == pytest.approx([0.0] + [r.time_s for r in world.rows][:-1], abs=1e-3)
    assert world.summary()["gaps"] == (2, 8)
    assert drive(sample_world(fps=15, frames=5), recording_pi) and sent[-1] is None  # regular frames: no clock sent
    with pytest.raises(ValueError, match="gaps"):
        sample_world(gaps=(3, 2))


def test_camera_noise_is_applied_to_every_frame_sent_seeded():
    from models.perturb import parse_perturbation
    from models.preprocess import decode_jpeg

    clean = sample_world(frames=3).observe()
    noisy = [sample_world(frames=3, perturbation=parse_perturbation("gaussian:0.1"), seed=s).observe() for s in (0, 0, 1)]
    assert noisy[0].jpeg == noisy[1].jpeg != noisy[2].jpeg  # seeded
    diff = np.abs(decode_jpeg(noisy[0].jpeg).astype(float) - decode_jpeg(clean.jpeg).astype(float)).mean()
    assert diff > 20  # N(0, 0.1) on [0, 1] is a standard deviation of 80 grey levels, before clipping
    assert sample_world(frames=3, perturbation=parse_perturbation("blur:2")).summary()["perturbation"] == "blur:2"


@pytest.mark.parametrize("source", ["sample", "lake_curves"])
def test_a_constant_zero_policy_leaves_the_road_on_curves(source):
    log, kw = (SAMPLE, {"geometry": RENDERER, "road": SAMPLE_ROAD}) if source == "sample" else (need(UDACITY / source), {})
    world = drive(RecordedWorld.from_dir(log, speed_mode="recorded", **kw), zero)
    s = world.summary()
    assert s["interventions"] >= 1 and s["autonomy_pct"] < 100 and s["interventions_path"] >= s["interventions"]
    hits = [r for r in world.rows if r.intervention]
    assert all(abs(r.centre_offset_m) > world.road.free_half_width_m or abs(r.heading_deg) > 30.0 for r in hits)
    after = [world.rows[r.frame + 1] for r in hits if r.frame + 1 < len(world.rows)]
    assert all(abs(r.view_offset_m) < 0.3 and abs(r.view_heading_deg) < 1.0 for r in after)  # back on the path


def test_views_past_the_centre_camera_are_filled_from_the_side_cameras_and_never_smeared():
    world = sample_world()
    i = 60
    _, cam, filled_side, _ = world.view_at(i, 0.0, 1.6, 0.0)  # 1.6 m left: the left camera, filled from the centre
    assert cam == "left"
    image, cam, filled, fill = world.view_at(i, 0.0, 0.3, math.radians(12))
    assert cam == "center" and filled > 0.0 and fill > 0.0
    # no column of the unseen band repeats the edge pixels: each unseen row is one flat colour
    _, valid = warp(world.image(i, "center")[..., :3], RENDERER, 0.3, math.radians(12))
    top = int(math.ceil(RENDERER.horizon_row))
    for r in range(0, top, 7):
        band = image[r][~valid[r]]
        assert len(band) == 0 or np.ptp(band, axis=0).max() <= 1
    smear = cv2.warpPerspective(world.image(i, "center")[..., :3], RENDERER.homographies(0.3, math.radians(12))[1],
                                (320, 160), borderMode=cv2.BORDER_REPLICATE)
    assert not np.array_equal(image[:top], smear[:top])


def test_warp_signs():
    """A camera turned left sees the far scene move right by f tan(angle); a camera moved left
    sees the near road move right, and the horizon stays."""
    img = cv2.imread(str(SAMPLE / "IMG" / sorted(p.name for p in (SAMPLE / "IMG").glob("center_*"))[40]))
    g = UDACITY_CAMERA
    turn = math.radians(10)
    _, sky = g.homographies(heading_rad=turn)
    p = sky @ np.array([160.0, g.principal_row, 1.0])
    shift = g.focal_px * math.tan(turn)
    assert p[0] / p[2] - 160.0 == pytest.approx(shift, abs=0.5)
    turned, valid = warp(img, g, heading_rad=turn)
    dx = int(round(shift))
    far = np.abs(turned[20:55, 60 + dx:200 + dx].astype(int) - img[20:55, 60:200].astype(int)).mean()
    assert far < 6 and valid[20:55, 60 + dx:200 + dx].all() and not valid[30, :dx - 2].any()
    moved, _ = warp(img, g, offset_m=0.5)
    for rows, expect_moved in ((slice(110, 130), True), (slice(0, 50), False)):
        (d, _), _ = cv2.phaseCorrelate(np.float32(cv2.cvtColor(img[rows], cv2.COLOR_BGR2GRAY)),
                                       np.float32(cv2.cvtColor(moved[rows], cv2.COLOR_BGR2GRAY)))
        assert (d > 5) if expect_moved else (abs(d) < 0.5)


@pytest.mark.slow
def test_calibration_recovers_the_renderers_geometry():
    pairs, steps = calibration_data([SAMPLE], frames=6)  # 6 triples: 61.5 rows, 0.920, 1.39 m on the sample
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


def test_warp_at_a_large_offset_reproduces_the_opposite_side_camera():
    """The right camera warped 1.84 m to the left (twice the calibration's offset) against the
    held-out left camera, on the real lake frames."""
    need(UDACITY / "lake_curves")
    from recordings.worlds.recorded.geometry import photometric_error

    pairs, _ = calibration_data([UDACITY / "lake_curves", UDACITY / "lake_recover"], frames=12)
    g = UDACITY_CAMERA
    warped = np.mean([photometric_error(*warp(right, g, 2 * g.side_offset_m), left, g, 2.0) for _, left, right in pairs])
    unwarped = np.mean([photometric_error(right, np.ones(right.shape[:2], bool), left, g, 2.0) for _, left, right in pairs])
    assert warped <= 1.5 * SIDE_ERROR_LIMIT and warped < 0.5 * unwarped, (warped, unwarped)


def wrong_way(name: str, out: Path) -> Path:
    """A shipped model with its output negated (the NCPs' output mapping): it steers the wrong way."""
    net, rec = load_model(ROOT / "models" / "pretrained" / f"{name}.pt")
    with torch.no_grad():
        for cell in net.ncps:
            cell.output_w.neg_()
            cell.output_b.neg_()
    return save_model(out, net, preprocess=rec["preprocess"], time_unit=rec["time_unit"],
                      nominal_dt_s=rec["nominal_dt_s"])


@pytest.mark.parametrize("source", ["sample", "lake_curves"])
@pytest.mark.slow
def test_bidil_replay_closed_loop_through_the_server(tmp_path, source):
    log = SAMPLE if source == "sample" else need(UDACITY / source)
    # the sample is bidil-sim's: the model trained there; on real frames, the frame default
    wrong_way_model = wrong_way("sim_cnn_dncp_v2" if source == "sample" else "cnn_dncp_v2_frame", tmp_path / "wrong.pt")
    kw, opts = ({"geometry": RENDERER, "road": SAMPLE_ROAD}, ["--camera", "renderer", "--half-width", "3.8"]) \
        if source == "sample" else ({}, [])
    zero_world = drive(RecordedWorld.from_dir(log, speed_mode="recorded", **kw), zero)
    zero_policy = zero_world.summary()
    r = run_cli("bidil-replay", str(log), "--closed-loop", "--model", str(wrong_way_model), "--speed", "recorded",
                *opts, "--report", str(tmp_path / "rep"), timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s == json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert s["frames"] == len(RecordedWorld.from_dir(log).todo) and s["protocol_errors"] == 0
    assert s["speed_mode"] == "recorded" and s["frames_per_s"] > 0
    # the wrong way fails: it leaves the road at least as often as not steering at all, and sooner
    assert s["interventions"] >= zero_policy["interventions"] >= 1 and s["autonomy_pct"] <= zero_policy["autonomy_pct"]
    with open(tmp_path / "rep" / "report.csv") as f:
        rows = list(csv.DictReader(f))
    first_wrong = next(i for i, row in enumerate(rows) if row["intervention"] == "True")
    assert first_wrong < next(r.frame for r in zero_world.rows if r.intervention)
    assert s["interventions_path"] >= zero_policy["interventions_path"]
    assert len(rows) == s["frames"] and sum(row["intervention"] == "True" for row in rows) == s["interventions"]
    for png, shape in (("offset.png", (360, 1000)), ("frames.png", (320, 960))):
        img = cv2.imread(str(tmp_path / "rep" / png))
        assert img is not None and img.shape[:2] == shape and img.std() > 10


def test_bidil_replay_closed_loop_drives_at_the_servers_speed_by_default(tmp_path, capsys):
    r = run_cli("bidil-replay", str(SAMPLE), "--closed-loop", "--model", "--frames", "120", "--fps", "20",
                "--camera", "renderer", "--centre", "images", "--report", str(tmp_path / "rep"), timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("autonomy_pct", "interventions", "interventions_path", "speed_mode", "fps"):
        assert key in s
    assert s["speed_mode"] == "server" and s["fps"] == 20 and s["frames"] == 120 and s["centre_line"] == "images"
    speeds = [float(row.split(",")[4]) for row in (tmp_path / "rep" / "report.csv").read_text().splitlines()[1:]]
    assert speeds[0] < 1.0 and 7.0 < max(speeds[-30:]) < 11.0  # the PI controller's 9 mph, from standstill
    code, err = run_main(replay_main, [str(SAMPLE), "--closed-loop", "--model", "--speed", "fast", "--report",
                                       str(tmp_path / "x")], capsys)  # bidil-replay's main, in process
    assert code == 2 and "--speed" in err


def test_closed_loop_bad_input_exit_codes(tmp_path, capsys):
    code, err = run_main(replay_main, [str(tmp_path), "--closed-loop", "--url", "ws://127.0.0.1:9"], capsys)
    assert code == 2 and "driving_log.csv" in err
    r = run_cli("bidil-replay", str(SAMPLE), "--closed-loop", "--url", "ws://127.0.0.1:9",
                "--report", str(tmp_path / "r"))
    assert r.returncode == 1 and json.loads(r.stdout.strip().splitlines()[-1])["protocol_errors"] == 1


def test_warp_at_a_large_heading_reproduces_a_later_frame():
    """Frames where the human turned 6+ degrees within half a second: the earlier frame warped to
    the later one's pose (forward, sideways and turned, from the path rebuilt with the bicycle
    model) against the later frame, on the real lake frames. The full pose beats the forward move
    alone, and half or one and a half times the turn: the heading the steering gives is the one
    the images show."""
    log = need(UDACITY / "lake_curves")
    from recordings.worlds.recorded.geometry import photometric_error
    from recordings.logs.path import recorded_path

    world = RecordedWorld.from_dir(log)
    p, g = recorded_path(world.todo), UDACITY_CAMERA
    pairs = []
    for k in range(0, len(world.todo) - 6, 3):
        lo, hi = p.segment_of(k)
        n = next((n for n in range(1, 7) if k + n < hi and abs(p.heading[k + n] - p.heading[k]) > math.radians(6)), None)
        if n is not None:
            pairs.append((k, k + n))
    assert len(pairs) >= 20

    def error(scale: float) -> float:
        errs = []
        for a, b in pairs[:20]:
            dx, dy = p.x[b] - p.x[a], p.y[b] - p.y[a]
            c, s = math.cos(p.heading[a]), math.sin(p.heading[a])
            fwd, left, turn = c * dx + s * dy, -s * dx + c * dy, p.heading[b] - p.heading[a]
            view, valid = warp(world.image(a, "center")[..., :3], g, scale * left, scale * turn, fwd)
            errs.append(photometric_error(view, valid, world.image(b, "center")[..., :3], g, 2.0))
        return float(np.mean(errs))

    full = error(1.0)
    assert full < 0.75 * error(0.0) and full < error(0.5) and full < error(1.5), full
