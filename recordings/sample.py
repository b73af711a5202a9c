"""The project's own sample recording, made by this code: the headless simulator's expert driver.

    python -m recordings.sample recordings/sample      # write it (deterministic)

It is not kept in git: `.ci/install` (and the test suite, if it is missing) writes it with
``ensure_sample``.

The pure-pursuit expert of bidil-sim drives the start of the "lake" track by day at 9 mph,
drifting off the centre line and back (recovery manoeuvres); the centre, left and right cameras
are written as the Udacity simulator writes them: 320x160 JPEGs at 15 Hz and driving_log.csv,
with relative paths.
"""

from __future__ import annotations

import argparse
import os
import shutil
from datetime import datetime, timezone
from pathlib import Path

from recordings.worlds.synthetic.world import FRAME_HZ, drive_track, expert_control
from recordings.logs.driving_log import DrivingLogWriter
from recordings.worlds.synthetic.track import TRACKS

START = datetime(2026, 1, 1, 12, 0, 0, tzinfo=timezone.utc)


def make_sample(out_dir: str | Path, frames: int = 150, seed: int = 0) -> Path:
    """Write `frames` frames of the expert's drive to `out_dir` (which must be empty or new)."""
    track = TRACKS["lake"]
    with DrivingLogWriter(out_dir, absolute_paths=False) as w:
        drive_track(track, "day", 1.0, expert_control(track, 9.0, seed), max_sim_s=(frames - 0.5) / FRAME_HZ,
              recorder=w, seed=seed, start_speed_mph=9.0, clock_start=START)
    return Path(out_dir)


def ensure_sample(out_dir: str | Path) -> Path:
    """The sample at `out_dir`, written first if it is not there. It is written beside the target
    and renamed into place, so an interrupted run never leaves a half-written sample behind, and
    processes that write it at once (pytest's workers) each write their own copy; the first
    rename wins (the sample is seeded, so the copies are the same)."""
    out_dir = Path(out_dir)
    if (out_dir / "driving_log.csv").is_file():
        return out_dir
    tmp = out_dir.with_name(f"{out_dir.name}.partial-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    make_sample(tmp)
    try:
        tmp.rename(out_dir)
    except OSError:  # another process put its copy in place first
        shutil.rmtree(tmp, ignore_errors=True)
        if not (out_dir / "driving_log.csv").is_file():
            raise
    return out_dir


if __name__ == "__main__":
    p = argparse.ArgumentParser(description="Write the sample recording.")
    p.add_argument("out_dir", type=Path)
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--if-missing", action="store_true",
                   help="write the default sample only if OUT_DIR has none (what .ci/install does)")
    a = p.parse_args()
    print(ensure_sample(a.out_dir) if a.if_missing else make_sample(a.out_dir, a.frames, a.seed))
