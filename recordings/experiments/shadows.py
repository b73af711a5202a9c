"""Does a model leave the road where the simulator draws cast shadows?

    python -m recordings.experiments.shadows LOG... [--report DIR...] [--model M...] [--json F]

The Udacity simulator casts the shadows of terrain and trees only at its higher graphics
qualities. Recorded at them, the road in shadow is dark and bluish (lit by the sky alone); at the
fastest quality it is never so. Per recording: the share of its frames whose road band (rows 70
to 130 of 160) is more than SHADED of such pixels (the largest channel under DARK of 255, blue at
least red + BLUE_OVER_RED and at least green; a heuristic, not a segmentation). Per closed-loop
report of bidil-replay (`bidil-replay LOG --model M --closed-loop --track T --report DIR`): its
departures split by whether a shaded frame was recorded in the WINDOW_S before each, and the
driven seconds split the same way, so that the two rates per 100 s can be set side by side. Per
model (open loop on the first LOG, every frame, the state as the server keeps it): how much of
the sharp steering it reproduces in shadow and out of it, on the rows whose label (smoothed over
SMOOTH_S) exceeds SHARP: the mean of its steering signed by the label's, over
the mean |label|.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

BAND = (70, 130)      # rows of a 160-row Udacity frame: the road ahead, below the horizon and above the hood
DARK = 110            # the largest channel below this (0-255)
BLUE_OVER_RED = 5     # blue at least red + this, and at least green
SHADED = 0.1          # a frame is shaded where more than this share of its band is
WINDOW_S = 2.0        # a departure is in shadow where a shaded frame was recorded this long before it
SHARP = 0.4           # normalised |steering| of a sharp bend's label
SMOOTH_S = 0.5        # seconds: the labels smoothed as the default recipe smooths them (its smooth_s)


def shaded_share(rgb: np.ndarray) -> float:
    """The share of an RGB uint8 frame's road band (BAND) that is dark, bluish asphalt."""
    band = rgb[BAND[0]:BAND[1]].astype(np.int16)
    r, g, b = band[..., 0], band[..., 1], band[..., 2]
    return float(((band.max(-1) < DARK) & (b >= r + BLUE_OVER_RED) & (b >= g)).mean())


def recording_shade(log: Path) -> dict[str, float]:
    """Each centre image's name in the recording `log` -> its shaded_share."""
    from PIL import Image

    from recordings.logs.driving_log import read_driving_log

    return {f.center.name: shaded_share(np.asarray(Image.open(f.center).convert("RGB")))
            for f in read_driving_log(log).frames}


def split_report(report: Path, shade: dict[str, float]) -> dict:
    """A closed-loop report's departures and driven seconds, in shadow (a shaded frame recorded in
    the WINDOW_S before) and out of it, with each side's rate per 100 s."""
    rows = list(csv.DictReader(open(Path(report) / "report.csv")))
    if any(r["image"] not in shade for r in rows):
        raise ValueError(f"{report}: its frames are not the recording's (a report of the first LOG is needed)")
    times = np.array([float(r["time_s"]) for r in rows])
    shaded = np.array([shade[r["image"]] > SHADED for r in rows])
    recent = np.zeros(len(rows), bool)  # a shaded frame within WINDOW_S before, this one included
    last = -np.inf
    for i, (t, s) in enumerate(zip(times, shaded)):
        last = t if s else last
        recent[i] = t - last <= WINDOW_S
    human = np.array([r["human"] == "True" for r in rows])
    starts = human & ~np.r_[False, human[:-1]]  # the first frame of each intervention
    dt = np.diff(times, prepend=0.0)
    out = {"report": str(report), "frames": len(rows)}
    summary = Path(report) / "summary.json"
    if summary.exists():  # the drive as bidil-replay summed it up
        whole = json.loads(summary.read_text())
        out |= {k: whole[k] for k in ("elapsed_s", "interventions", "autonomy_pct") if k in whole}
    for side, mask in (("in_shadow", recent), ("out_of_shadow", ~recent)):
        driven = float(dt[mask & ~human].sum())
        departures = int((starts & mask).sum())
        out[side] = {"departures": departures, "driven_s": round(driven, 1),
                     "per_100s": round(100 * departures / driven, 2) if driven else None}
    return out


def sharp_steering(model: Path, log: Path) -> dict:
    """`model` open loop on every frame of `log`: the share of the sharp labels' steering it
    reproduces on the shaded frames and on the others (see the module's docstring)."""
    import torch

    from models.checkpoint import load_model
    from models.dataset import load_recordings, segments, smooth_steering
    from models.evaluate import predict_segments
    from models.policy import DrivePolicy

    net, record = load_model(model)
    rec = load_recordings([log], ("center",), spec=record["preprocess"])[0]
    segs = segments(rec, 0, len(rec))
    with torch.no_grad():
        steering = predict_segments(DrivePolicy(net, record), segs, model.name)
    rows = np.concatenate([np.arange(s.lo, s.hi) for s in segs])
    label = np.concatenate([smooth_steering(rec.steering[s.lo:s.hi].astype(np.float32), rec.t[s.lo:s.hi], SMOOTH_S)
                            for s in segs])
    frames = rec.cameras["center"]
    shaded = np.array([shaded_share(np.asarray(frames[int(rec.frame_index[r])])) > SHADED for r in rows])
    out = {"model": str(model)}
    for side, mask in (("in_shadow", shaded), ("out_of_shadow", ~shaded)):
        sharp = mask & (np.abs(label) > SHARP)
        share = (np.sign(label[sharp]) * steering[sharp]).mean() / np.abs(label[sharp]).mean() if sharp.any() else None
        out[side] = {"sharp_rows": int(sharp.sum()), "reproduced": None if share is None else round(float(share), 3)}
    return out


def main(argv: list[str] | None = None) -> int:
    from models.results import markdown, stamp, write_results

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("logs", nargs="+", type=Path, help="recordings: driving_log.csv + IMG/")
    p.add_argument("--report", nargs="*", type=Path, default=[],
                   help="bidil-replay --closed-loop report folders of the first LOG, split by shadow")
    p.add_argument("--model", nargs="*", type=Path, default=[],
                   help="model files driven open loop on the first LOG: the sharp steering reproduced in shadow and out")
    p.add_argument("--json", type=Path, help="write the figures here")
    a = p.parse_args(argv)
    if a.json and a.json.exists():
        p.error(f"{a.json} exists; remove it or choose another file")
    started = stamp(argv)
    for log in a.logs:
        if not (log / "driving_log.csv").exists():
            p.error(f"{log}: no driving_log.csv")
    for m in a.model:
        if not m.is_file():
            p.error(f"{m}: no such model file")
    for report in a.report:
        if not (report / "report.csv").exists():
            p.error(f"{report}: no report.csv (a bidil-replay --closed-loop --report folder)")
    shades = {log: recording_shade(log) for log in a.logs}
    recordings = [{"log": str(log), "frames": len(s), "shaded_pct": round(100 * np.mean([v > SHADED for v in s.values()]), 1)}
                  for log, s in shades.items()]
    try:
        reports = [split_report(r, shades[a.logs[0]]) for r in a.report]
    except ValueError as e:
        p.error(str(e))
    models = [sharp_steering(m, a.logs[0]) for m in a.model]
    print(markdown(["recording", "frames", "shaded frames"],
                   [[r["log"], r["frames"], f"{r['shaded_pct']}%"] for r in recordings]))
    if reports:
        print()
        print(markdown(["report", "departures in shadow", "driven s", "per 100 s", "out of shadow", "driven s", "per 100 s"],
                       [[r["report"], *(r[side][k] for side in ("in_shadow", "out_of_shadow")
                                        for k in ("departures", "driven_s", "per_100s"))] for r in reports]))
    if models:
        print()
        print(markdown(["model", f"sharp rows (|label| > {SHARP}) in shadow", "steering reproduced",
                        "out of shadow", "steering reproduced"],
                       [[m["model"], *(m[side][k] for side in ("in_shadow", "out_of_shadow")
                                       for k in ("sharp_rows", "reproduced"))] for m in models]))
    if a.json:
        write_results(a.json, {"recordings": recordings, "reports": reports, "models": models,
                               "settings": {"band": BAND, "dark": DARK, "blue_over_red": BLUE_OVER_RED,
                                            "shaded": SHADED, "window_s": WINDOW_S, "sharp": SHARP}}, started)
    return 0


if __name__ == "__main__":
    sys.exit(main())
