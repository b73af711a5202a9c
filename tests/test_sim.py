"""The headless closed-loop simulator's parts: tracks, renderer, car, expert, closed loop."""

import json
import math

import numpy as np
import pytest

from recordings.logs.path import MPH
from recordings.worlds.car import TOP_SPEED_MPH, Car
from recordings.worlds.synthetic.world import drive_track, expert_control, pure_pursuit
from recordings.worlds.synthetic.render import WEATHERS, render
from recordings.worlds.synthetic.track import TRACKS
from tests.conftest import run_cli, start_server


def test_tracks_are_closed_and_differ_in_curvature():
    radii = {}
    for t in TRACKS.values():
        step = np.linalg.norm(np.diff(t.centre, axis=0, append=t.centre[:1]), axis=1)
        assert step.max() < 0.6 and step.min() > 0.4  # evenly sampled, closed (last -> first)
        radii[t.name] = 1 / np.abs(t.curvature()).max()
    assert len({round(r) for r in radii.values()}) == 3 and min(radii.values()) > 10


def test_track_frame_of_a_point():
    t = TRACKS["lake"]
    i = 200
    h = float(t.heading(i))
    x, y = t.centre[i] + 1.5 * np.array([-math.sin(h), math.cos(h)])  # 1.5 m to the left
    j, s, lateral = t.frame_of(x, y, hint=190)
    assert abs(j - i) <= 1 and lateral == pytest.approx(1.5, abs=0.05) and s == pytest.approx(t.s[i], abs=0.6)


def test_renderer_views_and_weathers():
    t = TRACKS["jungle"]
    x, y = t.centre[50]
    yaw = float(t.heading(50))
    frames = {w: render(t, x, y, yaw, w) for w in WEATHERS}
    for f in frames.values():
        assert f.shape == (160, 320, 3) and f.dtype == np.uint8
    assert frames["night"].mean() < 0.5 * frames["day"].mean()
    assert not np.array_equal(frames["rain"], frames["day"])
    left, right = render(t, x, y, yaw, camera="left"), render(t, x, y, yaw, camera="right")
    assert not np.array_equal(left, right)
    # on the road the bottom centre is asphalt; 30 m to the side it is ground
    off = render(t, x + 30 * math.sin(yaw), y - 30 * math.cos(yaw), yaw)
    road = np.array(t.road_rgb)
    assert np.abs(frames["day"][150, 100:220].astype(int) - road).mean() < 20
    assert np.abs(off[150, 100:220].astype(int) - road).mean() > 20



@pytest.mark.parametrize("name", ["lake", "jungle"])
def test_the_road_keeps_its_width_when_the_camera_turns(name):
    """A turned camera sees the same scene rotated: the pure-rotation homography (exact for any
    scene) of the straight-ahead view must show the road where the renderer draws it turned 15
    degrees. (The renderer once measured the road's width across the camera, not across the road,
    which narrowed it by 1/cos of the turn.) Pixels within 2 of the road's outline are left out."""
    import cv2

    from recordings.logs.camera import RENDERER_CAMERA, warp

    t = TRACKS[name]
    dist = lambda img, rgb: np.abs(img.astype(int) - rgb).sum(-1)
    is_road = lambda img: np.minimum(dist(img, t.road_rgb), dist(img, t.line_rgb)) < dist(img, t.ground_rgb)
    wrong = []
    for i in range(0, len(t.centre), len(t.centre) // 8):
        x, y = t.centre[i]
        yaw = float(t.heading(i))
        for deg in (-15.0, 15.0):
            view, valid = warp(render(t, x, y, yaw), RENDERER_CAMERA, 0.0, math.radians(deg))
            truth = is_road(render(t, x, y, yaw + math.radians(deg))).astype(np.uint8)
            k = np.ones((5, 5), np.uint8)
            inside = (cv2.erode(truth, k) == truth) & (cv2.dilate(truth, k) == truth) & valid
            wrong.append(((is_road(view) != truth.astype(bool)) & inside)[63:].sum() / inside[63:].sum())
    assert np.mean(wrong) < 3e-4, np.mean(wrong)

def test_car_limits():
    car = Car(0.0, 0.0, 0.0)
    for _ in range(600):
        car.step(0.0, 1.0, 1 / 15)
    assert car.speed_mph == pytest.approx(TOP_SPEED_MPH)
    assert car.x > 0 and abs(car.y) < 1e-9
    car.step(1.0, 0.0, 1 / 15)  # full right
    assert car.steering_deg == pytest.approx(-25.0) and car.yaw < 0
    car.step(5.0, -1.0, 10.0)  # clamped steering, full brake
    assert car.steering_deg == pytest.approx(-25.0) and car.v == 0.0
    assert MPH == pytest.approx(0.44704)


@pytest.mark.parametrize("name", sorted(TRACKS))
def test_the_expert_keeps_to_the_road(name):
    t = TRACKS[name]
    rep = drive_track(t, "day", 0.25, expert_control(t, 12.0))
    s = rep.summary()
    assert s["distance_laps"] >= 0.25 and s["time_off_road_s"] == 0.0
    assert s["max_cross_track_m"] < t.half_width_m
    assert 0 < s["mean_speed_mph"] <= 12.5


def test_pure_pursuit_steers_back_to_the_centre():
    t = TRACKS["desert"]
    h = float(t.heading(0))
    left_of_centre = Car(t.centre[0, 0] - 2 * math.sin(h), t.centre[0, 1] + 2 * math.cos(h), h)
    assert pure_pursuit(t, left_of_centre, 0) > 0  # positive steering turns right, towards the centre


def test_bidil_sim_against_a_server(tmp_path, model_file):
    with start_server(str(model_file)) as s:
        r = run_cli("bidil-sim", "--track", "lake", "--weather", "night", "--url", s.url, "--laps", "0.05",
                    "--report", str(tmp_path / "rep"), timeout=120)
        assert r.returncode == 0, r.stderr
        s.wait_for_line("disconnected")
        assert any(" 0 bad" in line for line in s.lines if "disconnected" in line)
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["frames"] > 0 and {"laps_completed", "time_off_road_s", "mean_cross_track_m",
                                      "max_cross_track_m", "mean_speed_mph"} <= set(summary)
    assert json.loads((tmp_path / "rep" / "sim.json").read_text()) == summary
    assert (tmp_path / "rep" / "path.png").stat().st_size > 1000


def test_expert_records_a_udacity_log(tmp_path):
    from recordings.logs.driving_log import read_driving_log

    r = run_cli("bidil-sim", "--track", "lake", "--expert", "--laps", "0.05", "--record", str(tmp_path / "rec"),
                "--report", str(tmp_path / "rep"), timeout=120)
    assert r.returncode == 0, r.stderr
    log = read_driving_log(tmp_path / "rec")
    assert len(log) > 10 and all(f.left and f.right for f in log.frames)
