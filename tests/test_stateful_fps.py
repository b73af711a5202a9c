"""A stateful model under other frame rates (issue 22): the shipped default keeps its LTC state
and ages it by the elapsed time, so driven closed loop at 10 and at 60 frames per second it
steers the same road the same way. Through a real bidil-drive told each frame period, in the
recorded world of a shared lake log (skipped without ../shared)."""

import pytest

from models.checkpoint import read_record
from models.defaults import DEFAULT_MODEL
from recordings.experiments.frame_rates import compare_rates
from tests.conftest import UDACITY, need

SECONDS = 30.0          # simulated seconds driven at each rate
STEERING_TOLERANCE = 0.015  # mean |steering difference| at the same simulated times (normalised): measured
                           # 0.0056 for the default shipped at 50acf48 (2026-12-24), 0.0164 for its frame twin (the
                           # default of 9070e02: 0.0084 and 0.0106; of 9486e9d: 0.0059 and 0.0098; of f1f2170 to
                           # 3c51336: 0.0044 to 0.0052 and 0.0078 to 0.0085)


@pytest.mark.parametrize("log", ["lake_curves"])
@pytest.mark.slow
def test_the_stateful_default_steers_the_same_at_10_and_60_fps(log):
    assert read_record(DEFAULT_MODEL)["time_unit"] == "second"  # it keeps and ages its state (--state auto: keep)
    r = compare_rates(DEFAULT_MODEL, need(UDACITY / log), SECONDS)
    assert r["mean_abs_steering_difference"] < STEERING_TOLERANCE, r
    assert abs(r["10_fps"]["autonomy_pct"] - r["60_fps"]["autonomy_pct"]) <= 2.0
    slow_m, fast_m = r["driven_m"]["10_fps"], r["driven_m"]["60_fps"]
    assert abs(slow_m - fast_m) < 0.05 * slow_m  # the same stretch of road
