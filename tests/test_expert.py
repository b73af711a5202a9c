"""The recorded path's expert: DAgger's labeller, driven itself as the recorded world's ceiling."""

import json

import pytest

from recordings.expert import PathExpert, expert_drive, smoothed_steering
from recordings.replay import main as replay_main
from recordings.scoring import expert_logs, pooled
from recordings.worlds.recorded.world import RecordedWorld
from tests.conftest import SAMPLE, UDACITY, need, run_cli, run_main


def test_the_expert_steers_back_to_the_path_and_follows_it_at_zero_deviation():
    world = RecordedWorld.from_dir(SAMPLE, frames=40)
    expert = PathExpert(world)
    assert expert.steering() == pytest.approx(smoothed_steering(world.todo)[0], abs=1e-9)  # on the path: the human
    world.offset_m = 1.0  # 1 m left of the path: steer right (+), more than the human did
    right = expert.steering()
    world.offset_m, world.heading_rad = -1.0, 0.0
    left = expert.steering()
    assert right > smoothed_steering(world.todo)[0] > left
    world.offset_m = 1.0  # aiming to be back in its 2 s at 3 mph, not at the sample's 9: a shorter lookahead
    assert PathExpert(world, return_mph=3.0).steering() > right


@pytest.mark.parametrize("speed_mode", ["server", "recorded"])
def test_the_expert_drives_the_sample_without_an_intervention(speed_mode):
    world = expert_drive(RecordedWorld.from_dir(SAMPLE, speed_mode=speed_mode))
    s = world.summary()
    assert s["frames"] >= 100 and s["interventions"] == 0 and s["autonomy_pct"] == 100.0
    assert s["max_abs_offset_m"] < 0.5  # it follows the human's line
    if speed_mode == "server":
        assert 8.5 < world.rows[-1].speed_mph < 9.5  # bidil-drive's PI controller at its default 9 mph


def test_the_expert_scores_the_real_lake_logs_at_100_percent_at_the_set_speed():
    logs = [need(UDACITY / "lake_curves"), need(UDACITY / "lake_recover")]
    runs = expert_logs(logs, "all", 600, speed_modes=("server",), track="lake")["server"]
    assert pooled(runs)["autonomy_pct"] == 100.0 and len(runs) == 2


def test_bidil_replay_expert_writes_the_report_and_needs_no_server(tmp_path, capsys):
    out = run_cli("bidil-replay", str(SAMPLE), "--closed-loop", "--expert", "--frames", "60",
                  "--report", str(tmp_path / "r"))
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["url"] == "expert" and summary["frames"] == 60 and summary["autonomy_pct"] == 100.0
    assert (tmp_path / "r" / "report.csv").is_file() and (tmp_path / "r" / "offset.png").is_file()
    code, err = run_main(replay_main, [str(SAMPLE), "--expert"], capsys)  # bidil-replay's main, in process
    assert code == 2 and "--expert goes with --closed-loop" in err


@pytest.mark.parametrize("args, centre, half_width", [
    (["--track", "jungle"], "paint", 5.1),                         # the track's own road
    (["--track", "jungle", "--half-width", "3"], "paint", 3.0),    # a width keeps the track's centre estimate
    (["--track", "jungle", "--centre", "path"], "path", 5.1),
    ([], "path", 3.99)])                                            # the lake's
def test_bidil_replay_judges_on_the_tracks_road_unless_told(tmp_path, args, centre, half_width):
    try:
        replay_main([str(SAMPLE), "--closed-loop", "--expert", "--frames", "20", "--report", str(tmp_path / "r"), *args])
    except SystemExit as e:
        assert not e.code, e.code
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["centre_line"] == centre and summary["road_half_width_m"] == half_width


def test_a_shorter_lookahead_follows_the_human_closer_at_the_recorded_speed():
    log = need(UDACITY / "lake_curves")
    tracked = {rs: expert_drive(RecordedWorld.from_dir(log, speed_mode="recorded", frames=600), return_s=rs).summary()
               for rs in (None, 0.5)}
    assert tracked[None]["interventions"] == tracked[0.5]["interventions"] == 0
    # 2 s ahead at 26 mph is 23 m: it cuts the bends by up to a metre; 0.5 s ahead by under 0.7 m
    assert tracked[0.5]["max_abs_offset_m"] < 0.7 < 1.0 < tracked[None]["max_abs_offset_m"]


def test_the_autonomy_table_has_the_expert_as_its_first_row(capsys):
    from recordings.experiments.autonomy import main

    main(["--expert", "--log", str(SAMPLE), "--part", "all"])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| the recorded path's expert")]
    assert len(rows) == 1 and rows[0].split(" | ")[1].startswith("100.0%")
    with pytest.raises(SystemExit):
        main(["--log", str(SAMPLE)])  # neither a model nor --expert
