"""The Udacity camera's calibration from the recordings themselves, and how well it warps.

    python -m recordings.experiments.calibration LOG_DIR... [--json OUT.json]

Fits the camera geometry on recordings with three cameras (recordings.worlds.recorded.geometry:
the centre image warped to the left and right cameras, 24 triples, and each frame to the next by
the distance the recorded speed covers, 24 straight steps) and prints the fit and the road
region's mean absolute grey-level errors, raw and after a 2 px blur, unwarped, warped with the
fit and, as the baseline, with a free homography per pair from ORB matches. --json also writes
them with the commit, date, machine and command (models/results.py); the fitted numbers are
recordings.logs.camera.UDACITY_CAMERA's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv: list[str] | None = None) -> None:
    from models.results import stamp, write_results
    from recordings.worlds.recorded.geometry import calibrate, calibration_data, calibration_errors, orb_homography_error

    p = argparse.ArgumentParser(prog="python -m recordings.experiments.calibration", description=__doc__.splitlines()[0])
    p.add_argument("logs", nargs="+", help="recordings with three cameras")
    p.add_argument("--json", type=Path, help="write the fit and its errors here (never overwritten)")
    a = p.parse_args(argv)
    if a.json is not None and a.json.exists():
        p.error(f"{a.json} exists; remove it or choose another file")
    started = stamp(argv)
    pairs, steps = calibration_data(a.logs)
    fitted = calibrate(pairs, steps)
    orb = orb_homography_error(pairs, fitted)
    out = {"logs": [str(x) for x in a.logs], "geometry": fitted.to_dict(), **calibration_errors(pairs, steps, fitted),
           "side_raw_orb_homography": round(orb[0], 2), "side_blurred_orb_homography": round(orb[1], 2)}
    print(json.dumps(out))
    if a.json is not None:
        write_results(a.json, out, started)


if __name__ == "__main__":
    main()
