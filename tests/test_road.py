"""The road as the recording tells it (recordings.worlds.recorded.road): the path rebuilt from speed
and steering, the centre line estimated from it, the road's half-width measured from the images,
checked against bidil-sim, where the truth is known; and the simulated time bidil-sim records."""

import json
from datetime import datetime

import numpy as np
import pytest

from recordings.logs.driving_log import DrivingLogWriter, read_driving_log
from recordings.logs.camera import RENDERER_CAMERA, UDACITY_CAMERA
from recordings.logs.path import recorded_path
from recordings.logs.public import JUNGLE_RECORDINGS, found
from recordings.worlds.recorded.road import (ROADS, centre_offsets, image_centre_offsets, measure_half_width,
                                             measure_paint_half_width, paint_centre_offsets)
from recordings.worlds.synthetic.track import TRACKS
from recordings.worlds.synthetic.world import FRAME_HZ, drive_track, expert_control, pure_pursuit
from tests.conftest import SAMPLE, UDACITY, need, run_cli


@pytest.fixture(scope="module")
def expert_drive(tmp_path_factory):
    """0.4 laps of the lake track by the drifting expert: the log, and bidil-sim's own record of
    the car's cross-track error at each row (the truth the estimate is checked against)."""
    out = tmp_path_factory.mktemp("expert") / "log"
    writer = DrivingLogWriter(out)
    track = TRACKS["lake"]
    rep = drive_track(track, "day", 0.4, expert_control(track, 12.0, seed=3), recorder=writer, seed=3,
                      clock_start=datetime(2026, 1, 1, 12))
    writer.close()
    return read_driving_log(out), rep


def test_the_rebuilt_path_is_the_driven_one(expert_drive):
    log, rep = expert_drive
    path = recorded_path(log.frames)
    driven = np.array(rep.path)  # bidil-sim's car after each frame
    start = np.array(TRACKS["lake"].centre[0])
    # the rebuilt path starts at the origin heading +x; the car started on the centre line's start heading
    h0 = float(TRACKS["lake"].heading(0))
    rot = np.array([[np.cos(h0), -np.sin(h0)], [np.sin(h0), np.cos(h0)]])
    rebuilt = (rot @ np.stack([path.x, path.y])).T + start
    err = np.linalg.norm(rebuilt[1:] - driven[:-1], axis=1)
    assert err.max() < 1.0 and np.median(err) < 0.3, err.max()
    assert path.s[-1] == pytest.approx(0.4 * TRACKS["lake"].length_m, rel=0.08)


def test_the_centre_line_estimate_follows_the_true_centre(expert_drive):
    log, rep = expert_drive
    estimate = centre_offsets(recorded_path(log.frames))
    truth = np.array(rep.cross_track)  # + left of bidil-sim's centre line
    err = np.abs(estimate - truth)
    assert np.abs(truth).max() > 1.0                    # the expert wanders
    assert np.median(err) < 0.35 and np.percentile(err, 95) < 1.0, (np.median(err), np.percentile(err, 95))
    assert np.corrcoef(estimate, truth)[0, 1] > 0.45
    # better than taking the human's path as the centre line, where the human strays most
    assert np.percentile(err, 95) < np.percentile(np.abs(truth), 95)


def test_the_centre_line_measured_in_the_images_is_closer_still(expert_drive):
    """The image estimate (road edges met with the path ahead) against bidil-sim's truth: within
    a few centimetres where the low-pass is off by tens."""
    log, rep = expert_drive
    path = recorded_path(log.frames)
    truth = np.array(rep.cross_track)
    err = np.abs(image_centre_offsets(log.frames, path, RENDERER_CAMERA, TRACKS["lake"].half_width_m) - truth)
    lowpass = np.abs(centre_offsets(path) - truth)
    assert np.median(err) < 0.05 and np.percentile(err, 95) < 0.25, (np.median(err), np.percentile(err, 95))
    assert np.percentile(err, 95) < 0.5 * np.percentile(lowpass, 95)


def test_the_half_width_measured_from_images_matches_the_renderers_road():
    measured = measure_half_width([SAMPLE], RENDERER_CAMERA)
    assert measured == pytest.approx(TRACKS["lake"].half_width_m, abs=0.3)


def test_the_lake_tracks_half_width_is_what_the_shared_logs_measure():
    logs = [need(UDACITY / "lake_curves"), need(UDACITY / "lake_recover")]
    assert measure_half_width(logs, UDACITY_CAMERA) == pytest.approx(ROADS["lake"].half_width_m, abs=0.05)


@pytest.fixture(scope="module")
def lane_keeper(tmp_path_factory):
    """0.3 laps of bidil-sim's jungle by a driver who keeps 1.5 m right of the painted centre line
    (a lane): the log, and bidil-sim's own cross-track error (m, + left of the centre line)."""
    out = tmp_path_factory.mktemp("lane") / "log"
    track = TRACKS["jungle"]

    def control(obs):
        car = obs.info["car"]
        return pure_pursuit(track, car, obs.info["index"], offset_m=-1.5), max(-1.0, min(1.0, 0.3 * (12 - car.speed_mph)))

    with DrivingLogWriter(out) as writer:
        rep = drive_track(track, "day", 0.3, control, recorder=writer, seed=3, clock_start=datetime(2026, 1, 1, 12))
    return read_driving_log(out), np.array(rep.cross_track)


def test_the_painted_centre_line_finds_the_drivers_lane_where_the_low_pass_takes_it_for_the_middle(lane_keeper):
    log, truth = lane_keeper
    path = recorded_path(log.frames)
    assert np.median(truth) == pytest.approx(-1.5, abs=0.2)
    paint, lowpass = (np.abs(f - truth) for f in (paint_centre_offsets(log.frames, path, RENDERER_CAMERA),
                                                  centre_offsets(path)))
    assert np.median(paint) < 0.1 and np.percentile(paint, 95) < 0.6, (np.median(paint), np.percentile(paint, 95))
    assert np.median(lowpass) > 1.2  # the low-pass puts the road's middle on the driver's lane
    # clipped with a half-width: the driver is kept 2.5 m of road from either edge, 3.6 - 2.5 = 1.1 m from the centre
    clipped = paint_centre_offsets(log.frames, path, RENDERER_CAMERA, TRACKS["jungle"].half_width_m)
    assert clipped.min() == pytest.approx(-1.1) and np.median(clipped) == pytest.approx(-1.1)


def test_the_centre_line_expert_drives_the_painted_line_where_the_path_expert_keeps_the_lane(lane_keeper):
    """The world's ceiling along its centre line (ceiling --line centre) on a lane keeper's road: it
    leaves the driver's lane for the painted line, and the road still holds it."""
    from recordings.expert import expert_drive
    from recordings.worlds.recorded.road import Road
    from recordings.worlds.recorded.world import RecordedWorld

    log, _ = lane_keeper
    road = Road(TRACKS["jungle"].half_width_m, centre="paint")
    drives = {line: expert_drive(RecordedWorld.from_dir(log.root, road=road, geometry=RENDERER_CAMERA), smooth_s=0,
                                 line=line) for line in ("path", "centre")}
    middle = {line: np.median(np.abs([r.centre_offset_m for r in w.rows])) for line, w in drives.items()}
    human = {line: np.median(np.abs([r.offset_m for r in w.rows])) for line, w in drives.items()}
    # the human keeps 1.5 m right of the line; the world's centre line is clipped 1.1 m from them (2.5 m of road)
    assert middle["path"] > 1.0 and human["path"] < 0.1
    assert middle["centre"] < 0.3 and human["centre"] > 0.8, (middle, human)
    assert all(w.summary()["interventions"] == 0 for w in drives.values())
    with pytest.raises(ValueError, match="line must be"):
        expert_drive(RecordedWorld.from_dir(log.root, road=road, geometry=RENDERER_CAMERA), line="lane")


def test_the_half_width_to_the_edge_lines_matches_the_renderers(lane_keeper):
    """bidil-sim paints its edge lines 0.13 to 0.37 m inside the road's edge: their centre is 0.25 m in."""
    log, _ = lane_keeper
    assert measure_paint_half_width([log.root], RENDERER_CAMERA) == pytest.approx(
        TRACKS["jungle"].half_width_m - 0.25, abs=0.15)


def test_the_jungle_tracks_half_width_is_what_its_public_recordings_measure():
    logs = [p for r, p in found(recordings=JUNGLE_RECORDINGS[:2])]
    if len(logs) < 2:
        pytest.skip("the public jungle recordings are not present (see recordings/logs/public.py)")
    assert ROADS["jungle"].centre == "paint"
    assert measure_paint_half_width(logs, UDACITY_CAMERA) == pytest.approx(ROADS["jungle"].half_width_m, abs=0.05)


def test_bidil_sim_record_stamps_simulated_time(tmp_path):
    r = run_cli("bidil-sim", "--track", "lake", "--expert", "--laps", "0.05", "--record", str(tmp_path / "log"),
                "--report", str(tmp_path / "rep"))
    assert r.returncode == 0, r.stderr[-2000:]
    t = np.array([f.timestamp_s for f in read_driving_log(tmp_path / "log").frames])
    assert len(t) > 20 and np.allclose(np.diff(t), 1 / FRAME_HZ, atol=2e-3)
    assert json.loads(r.stdout.strip().splitlines()[-1])["frames"] == len(t)


@pytest.mark.parametrize("offset_m, heading_deg, limit", [(0.0, 0.0, 5.0), (1.0, 0.0, 5.0), (0.0, 5.0, 7.0),
                                                          (1.5, 10.0, 12.0), (-1.5, -10.0, 12.0), (2.5, 0.0, 9.0)])
def test_synthesised_views_match_what_bidil_sim_renders_there(expert_drive_poses, offset_m, heading_deg, limit):
    """Where the truth is known: the recorded world's view from a deviated pose against bidil-sim's
    renderer at that pose (mean |RGB difference| below the horizon), better than the recorded frame
    sent unwarped."""
    import math

    from recordings.worlds.recorded.road import Road
    from recordings.worlds.recorded.world import RecordedWorld
    from recordings.worlds.synthetic.render import render

    log_dir, poses = expert_drive_poses
    world = RecordedWorld.from_dir(log_dir, geometry=RENDERER_CAMERA, road=Road(4.0))
    track, h = TRACKS["jungle"], math.radians(heading_deg)
    errors, baseline = [], []
    for i in range(20, len(poses) - 5, 60):
        x, y, yaw = poses[i]
        truth = render(track, x - offset_m * math.sin(yaw), y + offset_m * math.cos(yaw), yaw + h, "day").astype(int)
        view, *_ = world.view_at(i, 0.0, offset_m, h)
        recorded = world.image(i, "center")[..., :3].astype(int)
        view = recorded if view is None else view.astype(int)
        errors.append(np.abs(view - truth)[63:].mean())
        baseline.append(np.abs(recorded - truth)[63:].mean())
    assert np.mean(errors) < limit, np.mean(errors)
    if offset_m or heading_deg:
        assert np.mean(errors) < 0.8 * np.mean(baseline), (np.mean(errors), np.mean(baseline))


@pytest.fixture(scope="module")
def expert_drive_poses(tmp_path_factory):
    """0.3 laps of the jungle track (tight bends) by the expert, and the car's true pose at each row."""
    out = tmp_path_factory.mktemp("jungle") / "log"
    writer = DrivingLogWriter(out)
    track, poses = TRACKS["jungle"], []
    expert = expert_control(track, 12.0, seed=0)

    def control(obs):
        car = obs.info["car"]
        poses.append((car.x, car.y, car.yaw))
        return expert(obs)

    drive_track(track, "day", 0.3, control, recorder=writer, seed=0, clock_start=datetime(2026, 1, 1, 12))
    writer.close()
    return out, poses
