"""A stateful model under other frame rates (issue 22): the shipped default keeps its LTC state
and ages it by the elapsed time, so driven closed loop at 10 and at 60 frames per second it
steers the same road the same way. Through a real bidil-drive told each frame period, in the
recorded world of a shared lake log (skipped without ../shared)."""

import numpy as np
import pytest

from models.checkpoint import read_record
from models.defaults import DEFAULT_MODEL
from recordings.replay import closed_loop_replay, drive_server
from recordings.worlds.recorded.world import RecordedWorld
from tests.conftest import UDACITY, need

SECONDS = 30.0          # simulated seconds driven at each rate
STEERING_TOLERANCE = 0.015  # mean |steering difference| at the same simulated times (normalised): measured
                           # 0.0056 for the default shipped at 50acf48 (2026-12-24), 0.0164 for its frame twin (the
                           # default of 9070e02: 0.0084 and 0.0106; of 9486e9d: 0.0059 and 0.0098; of f1f2170 to
                           # 3c51336: 0.0044 to 0.0052 and 0.0078 to 0.0085)


def drive_at(model, log, fps: float):
    world = RecordedWorld.from_dir(log, fps=fps, frames=int(SECONDS * fps))
    with drive_server([str(model), "--fixed-dt", f"{1 / fps:.6f}", "--threads", "1"]) as server:
        closed_loop_replay(world, server.url, progress=False)
    return world


@pytest.mark.parametrize("log", ["lake_curves"])
@pytest.mark.slow
def test_the_stateful_default_steers_the_same_at_10_and_60_fps(log):
    assert read_record(DEFAULT_MODEL)["time_unit"] == "second"  # it keeps and ages its state (--state auto: keep)
    slow, fast = (drive_at(DEFAULT_MODEL, need(UDACITY / log), fps) for fps in (10, 60))
    t_slow = np.array([r.time_s for r in slow.rows])
    t_fast = np.array([r.time_s for r in fast.rows])
    steer_fast = np.interp(t_slow, t_fast, [r.steering for r in fast.rows])
    diff = float(np.abs(steer_fast - np.array([r.steering for r in slow.rows])).mean())
    assert diff < STEERING_TOLERANCE, diff
    assert abs(slow.summary()["autonomy_pct"] - fast.summary()["autonomy_pct"]) <= 2.0
    assert abs(slow.driven_m() - fast.driven_m()) < 0.05 * slow.driven_m()  # the same stretch of road
