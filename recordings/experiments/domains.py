"""The generalisation table: does a model drive roads and light it never trained on?

    python -m recordings.experiments.domains MODEL.pt... [--names ...] --work DIR
        [--tracks lake jungle desert] [--weathers day dusk night rain] [--seeds 0 1 2]
        [--speed 9] [--max-time 90]
        [--recorded NAME:TRACK:PART:LOG[,LOG...] ...] [--perturb brightness:0.3 brightness:-0.3 gamma:2
         blur:2 gaussian:0.1 jpeg:20]

1. **bidil-sim's cells.** Each model drives each track in each weather with each renderer seed,
   through one bidil-drive per model (a new connection, so a fresh state, per cell) at the set
   speed, for --max-time simulated seconds (or a lap). A cell is **held** when the car's centre
   never leaves the road. bidil-sim's jungle and desert are unseen by every model the project
   trains (none trains on bidil-sim's renders), so the cells test generalisation.
2. **The recorded world**, for each --recorded group (a name, its Udacity track, ``val`` for the
   held-out last 20% of each log or ``all``, the logs): every frame at the server's 9 mph, the
   road rule, clean and under each --perturb (models/perturb.py), with the world's ceiling (the
   recorded path's expert) on the same frames.

Results go to WORK/results.json as each cell ends (a stopped run continues where it was), with
the commit, date, machine and command (and under "continued" those of each later command that
added to it); the tables print at the end.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from recordings.worlds.synthetic.track import TRACKS as SIM_TRACKS
from recordings.worlds.synthetic.world import FRAME_HZ  # bidil-sim's frame rate

TRACKS = tuple(SIM_TRACKS)
PERTURBATIONS = ("brightness:0.3", "brightness:-0.3", "gamma:2", "blur:2", "gaussian:0.1", "jpeg:20")


def sim_cell(server_url: str, track: str, weather: str, seed: int, max_time_s: float) -> dict:
    """One bidil-sim drive through the server at `server_url`: its summary, and whether it held."""
    from recordings.driver import server_control
    from recordings.sim_client import SimulatorClient
    from recordings.worlds.synthetic.world import drive_track

    with SimulatorClient(server_url) as client:
        client.recv_reply()
        s = drive_track(SIM_TRACKS[track], weather, 1.0, server_control(client, strict=True), max_time_s,
                        seed=seed).summary()
    return {**s, "held": s["time_off_road_s"] == 0.0}


def parse_group(text: str) -> tuple[str, str, str, list[Path]]:
    """NAME:TRACK:PART:LOG[,LOG...] -> (name, track, part, logs); ValueError naming the form."""
    from recordings.worlds.recorded.road import ROADS

    parts = text.split(":", 3)
    if len(parts) != 4 or parts[1] not in ROADS or parts[2] not in ("val", "all") or not parts[3]:
        raise ValueError(f"--recorded takes NAME:TRACK:PART:LOG[,LOG...] with TRACK one of {sorted(ROADS)} and PART "
                         f"val or all, got {text!r}")
    logs = [Path(p) for p in parts[3].split(",")]
    missing = [str(p) for p in logs if not (p / "driving_log.csv").is_file()]
    if missing:
        raise ValueError(f"no driving_log.csv in {', '.join(missing)}")
    return parts[0], parts[1], parts[2], logs


def run(models: dict[str, Path], work: Path, tracks, weathers, seeds, speed_mph: float, max_time_s: float,
        groups: list[tuple[str, str, str, list[Path]]], perturbs: list[str], started: dict,
        progress: bool = True) -> dict:
    """Every cell of the table, resumed from WORK/results.json; returns the results."""
    from tqdm import tqdm

    from models.perturb import parse_perturbation
    from recordings.replay import drive_server
    from recordings.scoring import drive_logs, expert_logs, pooled

    work.mkdir(parents=True, exist_ok=True)
    saved = work / "results.json"
    results = json.loads(saved.read_text()) if saved.exists() else {**started, "sim": {}, "recorded": {}}
    if results["command"] != started["command"] or results["commit"] != started["commit"]:
        results.setdefault("continued", []).append(started)  # every command that added to it, with its commit

    def save() -> None:
        tmp = saved.with_suffix(".part")
        tmp.write_text(json.dumps(results, indent=1) + "\n")
        tmp.replace(saved)

    cells = [(t, w, s) for t in tracks for w in weathers for s in seeds]
    bar = tqdm(total=len(models) * (len(cells) + len(groups) * (1 + len(perturbs))), desc="domains", unit="cell",
               disable=not progress, file=sys.stderr)
    for name, model in models.items():
        done = results["sim"].setdefault(name, {})
        todo = [c for c in cells if f"{c[0]}/{c[1]}/{c[2]}" not in done]
        bar.update(len(cells) - len(todo))
        if todo:
            args = [str(model), "--speed", f"{speed_mph:g}", "--fixed-dt", f"{1 / FRAME_HZ:.6f}", "--threads", "1"]
            with drive_server(args) as server:
                for track, weather, seed in todo:
                    done[f"{track}/{weather}/{seed}"] = sim_cell(server.url, track, weather, seed, max_time_s)
                    save()
                    bar.update()
        for gname, track, part, logs in groups:
            for perturb in [None, *perturbs]:
                key = f"{gname}/{perturb or 'clean'}"
                rec = results["recorded"].setdefault(key, {})
                if "ceiling" not in rec and perturb is None:
                    rec["ceiling"] = pooled(expert_logs(logs, part, None, ("server",), track=track)["server"])
                if name not in rec:
                    kw = {} if perturb is None else {"perturbation": parse_perturbation(perturb)}
                    rec[name] = pooled(drive_logs(model, logs, part, None, ("server",), track=track, **kw)["server"])
                    save()
                bar.update()
    bar.close()
    return results


def sim_table(results: dict, tracks, seeds) -> str:
    lines = ["| model | " + " | ".join(tracks) + " | all |", "|---|" + "---|" * (len(tracks) + 1)]
    for name, cells in results["sim"].items():
        row, total, held = [], 0, 0
        for t in tracks:
            mine = [c for k, c in cells.items() if k.split("/")[0] == t and int(k.split("/")[2]) in seeds]
            row.append(f"{sum(c['held'] for c in mine)}/{len(mine)}")
            total, held = total + len(mine), held + sum(c["held"] for c in mine)
        lines.append(f"| {name} | " + " | ".join(row) + f" | {held}/{total} |")
    return "\n".join(lines)


def recorded_table(results: dict) -> str:
    keys = list(results["recorded"])
    if not keys:
        return ""
    names = [n for n in results["recorded"][keys[0]] if n != "ceiling"]
    lines = ["| frames | the world's ceiling | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for key, rec in results["recorded"].items():
        ceiling = results["recorded"].get(key.split("/")[0] + "/clean", {}).get("ceiling")
        cells = [f"{rec[n]['autonomy_pct']:.1f}% ({rec[n]['interventions']})" if n in rec else "" for n in names]
        head = f"{ceiling['autonomy_pct']:.1f}% ({ceiling['interventions']} in {ceiling['elapsed_s']:.0f} s)" if ceiling else ""
        lines.append(f"| {key} | {head} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    from models.perturb import parse_perturbation
    from models.results import stamp
    from recordings.worlds.synthetic.render import WEATHERS

    p = argparse.ArgumentParser(prog="python -m recordings.experiments.domains", description=__doc__.split("\n\n")[0])
    p.add_argument("models", nargs="+", type=Path)
    p.add_argument("--names", nargs="+", help="row names (default: the model files' stems)")
    p.add_argument("--work", type=Path, required=True, help="results.json goes here; a rerun continues it")
    p.add_argument("--tracks", nargs="+", choices=TRACKS, default=list(TRACKS))
    p.add_argument("--weathers", nargs="+", choices=WEATHERS, default=list(WEATHERS))
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--speed", type=float, default=9.0, help="the server's set speed, mph (default 9)")
    p.add_argument("--max-time", type=float, default=90.0, help="simulated seconds per bidil-sim cell (default 90)")
    p.add_argument("--recorded", nargs="+", default=[], metavar="NAME:TRACK:PART:LOG[,LOG...]",
                   help="recorded-world groups scored beside the cells")
    p.add_argument("--perturb", nargs="*", default=list(PERTURBATIONS), metavar="KIND:X",
                   help=f"camera perturbations for the recorded groups (default: {' '.join(PERTURBATIONS)})")
    a = p.parse_args(argv)
    names = a.names or [m.stem for m in a.models]
    if len(names) != len(a.models) or len(set(names)) != len(names):
        p.error("--names needs one distinct name per model")
    missing = [str(m) for m in a.models if not m.is_file()]
    if missing:
        p.error(f"no such model file: {', '.join(missing)}")
    try:
        groups = [parse_group(g) for g in a.recorded]
        for x in a.perturb:
            parse_perturbation(x)
    except ValueError as e:
        p.error(str(e))
    started = stamp(argv)
    results = run(dict(zip(names, a.models)), a.work, a.tracks, a.weathers, a.seeds, a.speed, a.max_time, groups,
                  a.perturb, started)
    print(f"bidil-sim, {a.max_time:g} s at {a.speed:g} mph, seeds {' '.join(map(str, a.seeds))}: cells held")
    print(sim_table(results, a.tracks, a.seeds))
    if groups:
        print("\nthe recorded world, every frame, 9 mph, the road rule: autonomy (departures)")
        print(recorded_table(results))


if __name__ == "__main__":
    main()
