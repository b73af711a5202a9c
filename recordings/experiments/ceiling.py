"""The recorded world's ceiling: does it judge the human's own line as on the road?

    python -m recordings.experiments.ceiling [LOG_DIR...] [--track lake|jungle] [--out FILE.json]
                                             [--plots DIR] [--check] [--smooth-s S] [--centre-max-turn-deg DEG]
                                             [--line path|centre]

Each recording (default: every training recording found, recordings.logs.public: the two shared
lake logs and the public lake and jungle ones), every frame, is driven in the recorded world of
its track by the recorded path's expert with the human's own steering (recordings/expert.py,
smooth_s=0: it follows the human's line), at the server's 9 mph and at the recorded speed. A
world that charges it charges a car that drives where the human drove: each of its departures
is the world's. A recording where it scores under 98% (``MIN_AUTONOMY``) is one the world cannot
judge; no model figure should be quoted on it. Each departure is named by its cause: ``edge``
(the car's centre past the road's edge, within a metre of the human's line: the road model)
or ``tracking`` (the expert over 1 m from the human's line, or past the 30-degree heading limit).

--check exits 1 when any recording is under the ceiling; --out writes the table as JSON (with
the commit, date, machine and command); --plots writes each drive's offset.png. --smooth-s 1.5
drives DAgger's labeller instead; --centre-max-turn-deg 360 judges in the world as it was before
2026-12-23 (the centre line's 30 m fit everywhere). --line centre drives the road's middle instead
of the human's line (the world's centre line: on the jungle, its painted line): does the world
let a car that keeps the middle of another driver's road through? Its departures are all called
tracking when it keeps over a metre from the human.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

MIN_AUTONOMY = 98.0
SPEED_MODES = ("server", "recorded")
TRACKING_M = 1.0   # a departure more than this from the human's line is the expert's own tracking


def causes(world) -> dict[str, int]:
    """The world's departures by cause: edge (the road model) or tracking (the expert's own)."""
    out = {"edge": 0, "tracking": 0}
    for r in world.rows:
        if r.intervention:
            off = abs(r.offset_m) > TRACKING_M or abs(r.heading_deg) >= world.max_heading_deg - 1e-6
            out["tracking" if off else "edge"] += 1
    return out


def ceiling(logs: dict[str, tuple[Path, str]], speed_modes=SPEED_MODES, smooth_s: float = 0.0,
            plots: Path | None = None, progress: bool = True, centre_max_turn_deg: float | None = None,
            line: str = "path") -> list[dict]:
    """name -> (folder, track) of recordings: one row per recording with the expert's summary at
    each speed mode (autonomy %, departures, elapsed s, their causes) and whether it reaches
    MIN_AUTONOMY at every one. centre_max_turn_deg: the road's (None: its track's; 360: the fixed
    30 m fit of the world before 2026-12-23); line: the expert's (recordings.expert.PathExpert)."""

    from tqdm import tqdm

    from recordings.expert import expert_drive
    from recordings.worlds.recorded.road import track_road
    from recordings.worlds.recorded.world import RecordedWorld, plot_offsets

    rows = []
    for name, (folder, track) in tqdm(logs.items(), desc="ceiling", unit="recording", disable=not progress):
        row = {"recording": name, "track": track}
        road = track_road(track, centre_max_turn_deg)
        for mode in speed_modes:
            world = expert_drive(RecordedWorld.from_dir(folder, road=road, speed_mode=mode), smooth_s=smooth_s,
                                 line=line)
            s = world.summary()
            row[mode] = {"autonomy_pct": s["autonomy_pct"], "interventions": s["interventions"],
                         "elapsed_s": s["elapsed_s"], "frames": s["frames"], "max_abs_offset_m": s["max_abs_offset_m"],
                         "human_past_edge_pct": s["human_past_edge_pct"], **causes(world)}
            if plots is not None:
                plots.mkdir(parents=True, exist_ok=True)
                plot_offsets(world, plots / f"{name}.{mode}.offset.png")
        row["rows"] = len(world.log.frames)
        row["ok"] = all(row[m]["autonomy_pct"] >= MIN_AUTONOMY for m in speed_modes)
        rows.append(row)
    return rows


def table(rows: list[dict], speed_modes=SPEED_MODES) -> str:
    head = {"server": "9 mph", "recorded": "recorded speed"}
    lines = ["| recording | track | rows | " + " | ".join(f"{head[m]}: autonomy (departures in s; edge / tracking)"
                                                         for m in speed_modes) + f" | >= {MIN_AUTONOMY:g}% |",
             "|---|---|---|" + "---|" * len(speed_modes) + "---|"]
    for r in rows:
        cells = [f"{r[m]['autonomy_pct']:.1f}% ({r[m]['interventions']} in {r[m]['elapsed_s']:.0f} s; "
                 f"{r[m]['edge']} / {r[m]['tracking']})" for m in speed_modes]
        lines.append(f"| {r['recording']} | {r['track']} | {r['rows']} | " + " | ".join(cells)
                     + f" | {'yes' if r['ok'] else 'no'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from models.results import stamp, write_results
    from recordings.expert import LINES
    from recordings.logs.public import training_recordings
    from recordings.worlds.recorded.road import ROADS, track_road

    p = argparse.ArgumentParser(prog="python -m recordings.experiments.ceiling", description=__doc__.split("\n\n")[0])
    p.add_argument("logs", nargs="*", type=Path, help="recordings (default: every training recording found)")
    p.add_argument("--track", choices=sorted(ROADS), default="lake", help="the track of the LOG_DIRs given (default lake)")
    p.add_argument("--speed-modes", nargs="+", choices=SPEED_MODES, default=list(SPEED_MODES))
    p.add_argument("--smooth-s", type=float, default=0.0,
                   help="the expert's steering smoothed over this many seconds (default 0: the human's own; "
                        "1.5: DAgger's labeller)")
    p.add_argument("--centre-max-turn-deg", type=float, metavar="DEG",
                   help="the centre line's fit narrows where the path turns more than DEG within it (default: the "
                        "track's, 60; 360: never, the world before 2026-12-23)")
    p.add_argument("--line", choices=LINES, default="path",
                   help="the line the expert drives: the human's (path, the default) or the world's centre line")
    p.add_argument("--out", type=Path, help="write the rows as JSON here (never overwritten)")
    p.add_argument("--plots", type=Path, help="write each drive's offset.png into this folder")
    p.add_argument("--check", action="store_true", help=f"exit 1 when a recording is under {MIN_AUTONOMY:g}%%")
    a = p.parse_args(argv)
    started = stamp(argv)
    if a.smooth_s < 0 or not math.isfinite(a.smooth_s):
        p.error("--smooth-s must be >= 0")
    if a.out is not None and a.out.exists():
        p.error(f"{a.out} exists; remove it or choose another file")
    logs = {d.name if d.name not in ("track", "data", "Data") else f"{d.parent.name}/{d.name}": (d, a.track)
            for d in a.logs} or training_recordings()
    if not logs:
        p.error("no recordings given and none found (see recordings/logs/public.py)")
    missing = [str(d) for d, _ in logs.values() if not (Path(d) / "driving_log.csv").is_file()]
    if missing:
        p.error(f"no driving_log.csv in {', '.join(missing)}")
    rows = ceiling(logs, a.speed_modes, a.smooth_s, a.plots, centre_max_turn_deg=a.centre_max_turn_deg, line=a.line)
    print(table(rows, a.speed_modes))
    below = [r["recording"] for r in rows if not r["ok"]]
    print(f"{len(rows) - len(below)} of {len(rows)} recordings at or above {MIN_AUTONOMY:g}%"
          + (f"; below: {', '.join(below)}" if below else ""))
    if a.out is not None:
        turn = track_road(a.track, a.centre_max_turn_deg).centre_max_turn_deg
        write_results(a.out, {"min_autonomy_pct": MIN_AUTONOMY, "smooth_s": a.smooth_s, "centre_max_turn_deg": turn,
                              "line": a.line,
                              "rows": rows}, started)
    return 1 if a.check and below else 0


if __name__ == "__main__":
    sys.exit(main())
