"""How close the recorded world's centre line is to the road's: its two estimates against the truth.

    python -m recordings.experiments.centre_lines [--log TRACK:LOG_DIR ...] [--json OUT.json]

1. **bidil-sim**, where the truth is known: 0.4 laps of each track by bidil-sim's drifting expert
   (seed 3, 12 mph), recorded as a log; the centre line estimated from that log against
   bidil-sim's own cross-track error at each row, as median and 95th-percentile absolute error
   (m), for the path's low-pass (the narrowing fit the lake's world uses, and the fixed 30 m fit
   it narrows from), the image estimate (road edges met with the path ahead) and the painted
   centre line (the jungle's world: the centre line's paint met with the path ahead).
2. **Real recordings** (TRACK lake or jungle), where the truth is not known but the human drove
   on the road: the share of rows (%) whose human each estimate puts past the road's edge, and
   the road's half-width measured from their images (m; recordings.worlds.recorded.road, each
   recording alone and a track's together; a track whose world reads the painted centre line,
   from it to the edge lines), beside the one the world uses (ROADS).
   Default: the shared lake logs and the public jungle recordings (recordings.logs.public) present.

Prints a table per part; --json writes them with the commit, date, machine and command
(models/results.py).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import replace
from datetime import datetime
from pathlib import Path

import numpy as np

FIXED_FIT_DEG = 360.0  # a window that never narrows: the fixed 30 m fit


def errors(estimate: np.ndarray, truth: np.ndarray) -> dict:
    err = np.abs(estimate - truth)
    return {"median_m": round(float(np.median(err)), 3), "p95_m": round(float(np.percentile(err, 95)), 3)}


def sim_track(track_name: str, laps: float = 0.4, seed: int = 3) -> dict:
    """bidil-sim's drifting expert on one track: each estimate's error against the truth (m)."""
    from recordings.logs.camera import RENDERER_CAMERA
    from recordings.logs.driving_log import DrivingLogWriter, read_driving_log
    from recordings.logs.path import recorded_path
    from recordings.worlds.recorded.road import centre_offsets, image_centre_offsets, paint_centre_offsets
    from recordings.worlds.synthetic.track import TRACKS
    from recordings.worlds.synthetic.world import drive_track, expert_control

    track = TRACKS[track_name]
    with tempfile.TemporaryDirectory() as tmp:
        writer = DrivingLogWriter(Path(tmp) / "log")
        rep = drive_track(track, "day", laps, expert_control(track, 12.0, seed=seed), recorder=writer, seed=seed,
                          clock_start=datetime(2026, 1, 1, 12))
        writer.close()
        log = read_driving_log(Path(tmp) / "log")
        path = recorded_path(log.frames)
        truth = np.array(rep.cross_track)
        return {"rows": len(log.frames), "lowpass": errors(centre_offsets(path), truth),
                "lowpass_fixed": errors(centre_offsets(path, max_turn_deg=FIXED_FIT_DEG), truth),
                "images": errors(image_centre_offsets(log.frames, path, RENDERER_CAMERA, track.half_width_m), truth),
                "paint": errors(paint_centre_offsets(log.frames, path, RENDERER_CAMERA), truth)}


def human_past_edge(track: str, log_dir: Path) -> dict:
    """A real recording: the share of rows (%) whose human each estimate puts past the road's edge."""
    from recordings.worlds.recorded.road import ROADS
    from recordings.worlds.recorded.world import RecordedWorld

    road = ROADS[track]
    lowpass = replace(road, centre="path")
    roads = {"lowpass": lowpass, "lowpass_fixed": replace(lowpass, centre_max_turn_deg=FIXED_FIT_DEG),
             "images": replace(road, centre="images"), "paint": replace(road, centre="paint")}
    out = {}
    for name, r in roads.items():
        world = RecordedWorld.from_dir(log_dir, road=r)
        out[name] = world.summary()["human_past_edge_pct"]
        out["rows"] = len(world.todo)
    return out


def half_widths(logs: list[tuple[str, Path]]) -> dict:
    """Per track: the half-width (m) the world uses, and that measured from the images of its
    recordings together and of each alone."""
    from recordings.logs.camera import UDACITY_CAMERA
    from recordings.worlds.recorded.road import ROADS, measure_half_width, measure_paint_half_width

    out = {}
    for track in dict.fromkeys(t for t, _ in logs):
        mine = [q for t, q in logs if t == track]
        measure = measure_paint_half_width if ROADS[track].centre == "paint" else measure_half_width
        out[track] = {"used_m": ROADS[track].half_width_m, "to": "edge lines" if measure is measure_paint_half_width
                      else "asphalt", "together_m": round(measure(mine, UDACITY_CAMERA), 2),
                      "each_m": {str(q): round(measure([q], UDACITY_CAMERA), 2) for q in mine}}
    return out


def tables(result: dict) -> str:
    from models.results import markdown

    m = lambda e: f"{e['median_m']:.3f} / {e['p95_m']:.2f} m"  # noqa: E731
    return ("bidil-sim's drifting expert, 0.4 laps (seed 3): |estimate - truth|, median / p95\n"
            + markdown(["track", "low-pass (narrowing fit)", "low-pass (fixed 30 m fit)", "images", "paint"],
                       [[f"bidil-sim {t}", m(r["lowpass"]), m(r["lowpass_fixed"]), m(r["images"]), m(r["paint"])]
                        for t, r in result["sim"].items()])
            + "\nreal recordings: rows whose human the estimate puts past the road's edge\n"
            + markdown(["recording", "track", "rows", "low-pass (narrowing fit)", "low-pass (fixed 30 m fit)", "images",
                        "paint"],
                       [[r["recording"], r["track"], r["rows"], *[f"{r[k]:.1f}%" for k in ("lowpass", "lowpass_fixed",
                                                                                             "images", "paint")]]
                        for r in result["real"]])
            + "\nthe road's half-width: used by the world, measured from the images\n"
            + markdown(["track", "used", "measured, together", "measured, one by one"],
                       [[t, f"{w['used_m']:g} m", f"{w['together_m']:.2f} m",
                         ", ".join(f"{x:.2f}" for x in w["each_m"].values()) + " m"]
                        for t, w in result["half_widths"].items()]))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m recordings.experiments.centre_lines", description=__doc__.splitlines()[0])
    p.add_argument("--log", nargs="+", metavar="TRACK:LOG_DIR", help="real recordings (default: the shared lake logs "
                   "and the public jungle recordings present)")
    p.add_argument("--json", type=Path, help="write the results here (never overwritten)")
    a = p.parse_args(argv)
    from models.results import stamp, write_results
    from recordings.worlds.recorded.road import ROADS
    from recordings.worlds.synthetic.track import TRACKS

    if a.json is not None and a.json.exists():
        p.error(f"{a.json} exists; remove it or choose another file")
    logs = []
    for item in a.log or []:
        track, _, log = item.partition(":")
        if track not in ROADS or not (Path(log) / "driving_log.csv").is_file():
            p.error(f"--log takes TRACK:LOG_DIR with TRACK one of {sorted(ROADS)} and a recording's folder, got {item!r}")
        logs.append((track, Path(log)))
    if not logs:
        from recordings.logs.public import JUNGLE_RECORDINGS, found, shared_lake_logs

        logs = [("lake", q) for q in shared_lake_logs() if (q / "driving_log.csv").is_file()]
        logs += [("jungle", q) for _, q in found(recordings=JUNGLE_RECORDINGS)]
    started = stamp(argv)
    result = {"sim": {t: sim_track(t) for t in TRACKS},
              "real": [{"recording": str(q), "track": t, **human_past_edge(t, q)} for t, q in logs],
              "half_widths": half_widths(logs)}
    print(tables(result), end="")
    if a.json is not None:
        write_results(a.json, result, started)
    else:
        print(json.dumps(result))


if __name__ == "__main__":
    main()
