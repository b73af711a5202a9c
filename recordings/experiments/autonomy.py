"""The autonomy table: models driven closed loop in the recorded world of real camera logs, at
the server's set speed and at the recorded speed, with road-relative and path-relative
interventions.

    python -m recordings.experiments.autonomy MODEL.pt... --log DIR... [--part val] [--frames 400]
                                              [--track lake|jungle] [--names ...] [--json OUT.json]
                                              [--speeds server recorded] [--centre-max-turn-deg DEG]
                                              [--expert [--expert-return-s S] [--expert-smooth-s S]]
                                              [--against NAME]

For each model, one bidil-drive (told the simulated frame period) drives every log's recorded
world twice: speed from the server's throttle (bidil-drive's default 9 mph) and the recorded
speed. Pooled over the logs: autonomy (NVIDIA's formula on the summed interventions and elapsed
time), interventions charged where the car would leave the road, the 1 m-from-the-path count
beside it, and the mean |offset from the estimated centre line|. --speeds keeps one of the two;
--centre-max-turn-deg 360 scores in the world as it was before 2026-12-23 (the centre line's
30 m fit everywhere, hairpins included). Prints a Markdown table; with
--expert its first row is the recorded path's expert (recordings/expert.py: its
pose known, no camera, aiming --expert-return-s ahead as the recovery labels do), with the
human's own steering: the world's ceiling on those frames. With --expert-smooth-s 1.5 it is
DAgger's labeller: what a model that learned those labels perfectly would score. --against
NAME compares every row with that one, log by log (recordings/experiments/compare.py).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict
from pathlib import Path

from models.results import stamp, write_results
from recordings.experiments.compare import paired_difference, runs_units
from recordings.scoring import drive_logs, expert_logs, pooled
from recordings.worlds.recorded.road import CENTRE_MAX_TURN_DEG, track_road


def main(argv=None) -> None:
    from tqdm import tqdm

    p = argparse.ArgumentParser(prog="python -m recordings.experiments.autonomy", description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="*", type=Path)
    p.add_argument("--log", nargs="+", type=Path, required=True)
    p.add_argument("--part", choices=("all", "val"), default="val")
    p.add_argument("--frames", type=int, help="frames driven per log and speed at most")
    p.add_argument("--track", choices=("lake", "jungle"), default="lake", help="the Udacity track the logs are of")
    p.add_argument("--names", nargs="+", help="row names (default: the model files' stems)")
    p.add_argument("--json", type=Path, help="write every run's summary here, stamped with the commit, date, machine "
                                              "and command (never overwritten)")
    p.add_argument("--against", metavar="NAME",
                   help="after the table, each row against this one (a --names name, or 'expert'): the paired "
                        "difference in departures per 100 s over the logs, its 95%% bootstrap interval and the verdict "
                        "(recordings/experiments/compare.py)")
    p.add_argument("--speeds", nargs="+", choices=("server", "recorded"), default=["server", "recorded"],
                   help="the speed modes driven (default both)")
    p.add_argument("--centre-max-turn-deg", type=float, metavar="DEG",
                   help=f"the centre line's fit narrows where the path turns more than DEG within it (default "
                        f"{CENTRE_MAX_TURN_DEG:g}; 360: never, the world before 2026-12-23)")
    p.add_argument("--expert", action="store_true", help="a first row: the recorded path's expert (the world's ceiling)")
    p.add_argument("--expert-return-s", type=float, metavar="S",
                   help="the expert aims S seconds ahead (default: the recovery labels' 2 s)")
    p.add_argument("--expert-smooth-s", type=float, default=0.0, metavar="S",
                   help="the expert's steering: the human's smoothed over S s (default 0, the human's own; 1.5: "
                        "DAgger's labeller)")
    a = p.parse_args(argv)
    started = stamp(argv)
    if a.expert_smooth_s < 0:
        p.error("--expert-smooth-s must be >= 0")
    if a.json is not None and a.json.exists():
        p.error(f"{a.json} exists; remove it or choose another file")
    road = track_road(a.track, a.centre_max_turn_deg)
    if not a.models and not a.expert:
        p.error("give a model, or --expert")
    names = a.names or [m.stem for m in a.models]
    if len(names) != len(a.models):
        p.error("--names needs one name per model")
    if a.against and a.against not in names and not (a.against == "expert" and a.expert):
        p.error(f"--against {a.against}: not a row of the table ({', '.join(names + ['expert'] * a.expert)})")
    head = {"server": "set speed", "recorded": "recorded speed"}
    print("| model | " + " | ".join(f"{head[m]}: autonomy | interventions (road) | at 1 m from the path | "
                                   "mean abs centre offset m" for m in a.speeds) + " |")
    print("|---|" + "---|---|---|---|" * len(a.speeds))
    every = {}
    expert = "the recorded path's expert" + ("" if a.expert_return_s is None else f", {a.expert_return_s:g} s ahead") \
        + (f", smoothed {a.expert_smooth_s:g} s" if a.expert_smooth_s else "")
    drivers = ([(expert, None)] if a.expert else []) + list(zip(names, a.models))
    for name, model in tqdm(drivers, desc="models", unit="model", file=sys.stderr):
        runs = (expert_logs(a.log, a.part, a.frames, a.speeds, track=a.track, return_s=a.expert_return_s,
                            smooth_s=a.expert_smooth_s, road=road) if model is None
                else drive_logs(model, a.log, a.part, a.frames, a.speeds, track=a.track, road=road))
        every[name] = {m: {"pooled": pooled(runs[m]), "runs": runs[m]} for m in a.speeds}
        cells = []
        for mode in a.speeds:
            s = pooled(runs[mode])
            cells += [f"{s['autonomy_pct']:.1f}% ({s['elapsed_s']:.0f} s, {s['mean_speed_mph']:.0f} mph)",
                      str(s["interventions"]), str(s["interventions_path"]), f"{s['mean_abs_centre_offset_m']:.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    if a.against:
        base = expert if a.against == "expert" else a.against
        for mode in a.speeds:
            for name in every:
                if name != base:
                    c = paired_difference(runs_units(every[name][mode]["runs"]), runs_units(every[base][mode]["runs"]))
                    every[name][mode][f"against {base}"] = asdict(c)
                    print(f"{name} against {base} ({mode} speed): {c}")
    if a.json:
        write_results(a.json, {"track": a.track, "part": a.part, "frames": a.frames,
                               "centre_max_turn_deg": road.centre_max_turn_deg, "models": every}, started)


if __name__ == "__main__":
    main()
