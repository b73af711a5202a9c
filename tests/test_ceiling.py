"""The recorded world's ceiling (recordings/experiments/ceiling.py): the recorded path's expert,
steering with the human's own steering, is not charged for driving where the human drove, on a
generated jungle-like recording with two hairpins, and on every real training recording present.
The world still charges a car that leaves the road."""

import dataclasses
import json
from datetime import datetime, timedelta, timezone

import numpy as np
import pytest

from recordings.experiments.ceiling import MIN_AUTONOMY, causes, ceiling, main as ceiling_main
from recordings.expert import expert_drive
from recordings.logs.driving_log import DrivingLogWriter
from recordings.logs.path import MPH
from recordings.logs.public import training_recordings
from recordings.worlds.recorded.road import CENTRE_WINDOW_M, ROADS, centre_windows
from recordings.worlds.recorded.world import RecordedWorld
from server.controller import PIController
from tests.conftest import synthetic_jpeg

# the jungle's low-pass centre line at the 2.5 m it used before its painted line was read (2026-12-24): these
# synthetic frames have no paint, so the low-pass is what the hairpins test either way
JUNGLE = dataclasses.replace(ROADS["jungle"], half_width_m=2.5, centre="path")
FIXED_WINDOW = dataclasses.replace(JUNGLE, centre_max_turn_deg=360.0)  # the 30 m fit everywhere, as before


@pytest.fixture(scope="module")
def hairpins(tmp_path_factory):
    """A keyboard driver at 12 mph, 10 rows a second: 6 s straight with a zigzag (full lock for
    one row in ten, each way), a hairpin to the right at full lock (3.6 s: 190 degrees at a
    5.6 m radius), 2 s straight, the same hairpin to the left, 6 s straight. Real JPEGs."""
    root = tmp_path_factory.mktemp("hairpins") / "log"
    zigzag = [(1.0 if i % 20 == 5 else -1.0 if i % 20 == 15 else 0.0) for i in range(60)]
    steering = zigzag + [1.0] * 36 + [0.0] * 20 + [-1.0] * 36 + [0.0] * 60
    jpeg = synthetic_jpeg(0, size=(64, 32), quality=60)
    t0 = datetime(2026, 1, 1, 12, tzinfo=timezone.utc)
    with DrivingLogWriter(root) as log:
        for i, s in enumerate(steering):
            log.write(jpeg, s, 0.3, 12.0, when=t0 + timedelta(seconds=0.1 * i), left=jpeg, right=jpeg)
    return root


def test_the_window_shrinks_in_the_hairpins_and_not_for_a_zigzag(hairpins):
    world = RecordedWorld.from_dir(hairpins, road=JUNGLE)
    w = centre_windows(world.path)
    assert np.all(w[:15] == CENTRE_WINDOW_M) and np.all(w[-15:] == CENTRE_WINDOW_M)  # the zigzag keeps the whole window
    assert w[60:152].max() < 10.0  # in and between the hairpins (an S: the heading spans 380 degrees)


def test_the_fixed_window_charges_the_humans_line_and_the_shrinking_one_does_not(hairpins):
    before = expert_drive(RecordedWorld.from_dir(hairpins, road=FIXED_WINDOW), smooth_s=0).summary()
    assert before["human_past_edge_pct"] > 20 and before["interventions"] >= 1  # the fit cut the hairpins
    for mode in ("server", "recorded"):
        after = expert_drive(RecordedWorld.from_dir(hairpins, road=JUNGLE, speed_mode=mode), smooth_s=0).summary()
        assert after["human_past_edge_pct"] == 0.0 and after["interventions"] == 0 and after["autonomy_pct"] == 100.0
        assert after["max_abs_offset_m"] < 1.0  # it drove the human's line


def test_the_world_still_charges_a_car_that_does_not_take_the_hairpin(hairpins):
    world = RecordedWorld.from_dir(hairpins, road=JUNGLE)
    speed = PIController()
    while not world.done():
        world.locate()
        world.advance(0.0, speed.update(world.v / MPH, 0.0))
    assert world.summary()["interventions"] >= 2  # once per hairpin


def test_the_ceiling_command_checks_writes_its_stamped_json_and_never_overwrites(hairpins, tmp_path, capsys):
    out = tmp_path / "ceiling.json"
    assert ceiling_main([str(hairpins), "--track", "jungle", "--out", str(out), "--check"]) == 0
    printed = capsys.readouterr().out
    assert "| log | jungle | 212 | 100.0% (0 in" in printed and "1 of 1 recordings at or above 98%" in printed
    saved = json.loads(out.read_text())
    assert {"commit", "date", "machine", "command"} <= set(saved) and saved["rows"][0]["ok"] is True
    assert "ceiling" in saved["command"] and "--check" in saved["command"]
    with pytest.raises(SystemExit):
        ceiling_main([str(hairpins), "--out", str(out)])  # exists: refused before any drive
    assert out.read_text() == json.dumps(saved, indent=1) + "\n"
    with pytest.raises(SystemExit):
        ceiling_main([str(tmp_path)])  # no driving_log.csv


def test_the_labellers_smoothing_drifts_it_from_the_humans_line_on_a_keyboard_hairpin(hairpins):
    """DAgger's labeller (1.5 s smoothing) turns one-row full locks into half locks and falls
    behind the human's line; the ceiling's expert (the human's own steering) does not."""
    rows = {sm: ceiling({"log": (hairpins, "jungle")}, ("server",), sm, progress=False)[0]["server"] for sm in (0.0, 1.5)}
    assert rows[1.5]["max_abs_offset_m"] > 0.5 > 2 * rows[0.0]["max_abs_offset_m"]


def test_a_departure_is_named_by_its_cause(hairpins):
    narrow = expert_drive(RecordedWorld.from_dir(hairpins, road=dataclasses.replace(JUNGLE, half_width_m=0.1)),
                          smooth_s=1.5)
    assert causes(narrow)["edge"] >= 1 and causes(narrow)["tracking"] == 0  # charged within 1 m of the human's line
    world = RecordedWorld.from_dir(hairpins, road=JUNGLE)
    while not world.done():  # a car that never steers: charged far from the human's line
        world.locate()
        world.advance(0.0, 0.3)
    assert causes(world) == {"edge": 0, "tracking": world.summary()["interventions"]}


@pytest.mark.slow
def test_the_ceiling_holds_on_every_training_recording_present():
    logs = training_recordings()
    if not any(track == "jungle" for _, track in logs.values()):
        pytest.skip("no public jungle recording under BIDIL_PUBLIC_DATA (recordings/logs/public.py)")
    rows = ceiling(logs, progress=False)
    low = {r["recording"]: (r["server"]["autonomy_pct"], r["recorded"]["autonomy_pct"]) for r in rows if not r["ok"]}
    assert not low, f"under {MIN_AUTONOMY}%: {low}"
