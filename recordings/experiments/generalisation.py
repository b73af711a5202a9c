"""The paper's generalisation experiment, closed loop, in the headless simulator.

    python -m recordings.experiments.generalisation --work sim-experiment [--epochs 10] [--laps 2]

1. The pure-pursuit expert records `--laps` laps of the "lake" track by day (three cameras,
   recovery manoeuvres included).
2. Every architecture is trained on it twice: frame mode (the paper: each frame from a zero
   state) and sequence mode (16-frame windows, the state carried).
3. Each model drives one lap closed loop through bidil-drive with the simulator's bytes, in the
   state mode it was trained for (frame models reset the state every frame, sequence models keep
   it): on the training track by day, on an unseen track ("jungle") by day, and on the training
   track at night.
Prints a Markdown table and writes results.json in --work. The frame-mode cnn_dncp_v2 model is
also written as --ship (models/pretrained/sim_cnn_dncp_v2.pt), the model CI drives a lap with.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from models.nets import ARCHITECTURES
from models.results import stamp
from models.train import train
from models.training_run import TrainConfig

CONDITIONS = [("lake", "day", "seen: training track, day"), ("jungle", "day", "unseen track"),
              ("lake", "night", "unseen light: night")]
SHIP = Path(__file__).resolve().parents[2] / "models" / "pretrained" / "sim_cnn_dncp_v2.pt"


def closed_loop(model: Path, track: str, weather: str, state: str, report: Path) -> dict:
    from recordings.sim_cli import main as sim_main

    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        sim_main(["--track", track, "--weather", weather, "--model", str(model), "--laps", "1", "--state", state,
                  "--max-time", "150", "--report", str(report)])
    return json.loads(out.getvalue().strip().splitlines()[-1])


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--work", type=Path, default=Path("sim-experiment"))
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--lr", type=float, default=1e-3,
                   help="Adam learning rate (default 1e-3: at 1e-4, 10 epochs of 2 laps leave every model understeering)")
    p.add_argument("--laps", type=float, default=2.0, help="expert laps recorded for training")
    p.add_argument("--archs", nargs="+", default=list(ARCHITECTURES))
    p.add_argument("--ship", type=Path, default=SHIP)
    a = p.parse_args(argv)
    from recordings.worlds.synthetic.world import drive_track, expert_control
    from recordings.logs.driving_log import DrivingLogWriter
    from recordings.worlds.synthetic.track import TRACKS

    a.work.mkdir(parents=True, exist_ok=True)
    data = a.work / "expert_lake_day"
    if not data.exists():
        t0 = time.perf_counter()
        with DrivingLogWriter(data) as w:
            drive_track(TRACKS["lake"], "day", a.laps, expert_control(TRACKS["lake"], 12.0), recorder=w)
        print(f"recorded {w.rows} expert frames in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    results = json.loads((a.work / "results.json").read_text()) if (a.work / "results.json").exists() else {}
    started = stamp(argv)  # each result names the commit, date, machine and command that made it
    for arch in a.archs:
        for mode, state in (("frame", "reset"), ("sequence", "keep")):
            key = f"{arch}/{mode}"
            if key in results:
                continue
            model = a.work / f"{arch}_{mode}.pt"
            if not model.exists():
                train(TrainConfig(logs=[str(data)], arch=arch, out=str(model), mode=mode, epochs=a.epochs, lr=a.lr,
                                  stride=4, precision="bf16" if mode == "sequence" else "fp32", progress=False))
            runs = {}
            for track, weather, _ in CONDITIONS:
                runs[f"{track}/{weather}"] = closed_loop(model, track, weather, state,
                                                         a.work / "drives" / f"{arch}_{mode}_{track}_{weather}")
            results[key] = {"arch": arch, "mode": mode, "state": state, "runs": runs, "made": started}
            (a.work / "results.json").write_text(json.dumps(results, indent=2) + "\n")
            print(f"{key}: " + ", ".join(f"{k} {v['distance_laps']:.2f} laps" for k, v in runs.items()),
                  file=sys.stderr, flush=True)
    shipped = a.work / "cnn_dncp_v2_frame.pt"
    if shipped.exists() and a.ship:
        shutil.copyfile(shipped, a.ship)
    print(table(results))


def table(results: dict) -> str:
    head = "| model | trained / state | " + " | ".join(c for _, _, c in CONDITIONS) + " |"
    lines = [head, "|---|---|" + "---|" * len(CONDITIONS)]
    for r in results.values():
        cells = []
        for track, weather, _ in CONDITIONS:
            s = r["runs"][f"{track}/{weather}"]
            cells.append(f"{s['distance_laps']:.2f} laps, off {s['time_off_road_s']:.0f} s, xte {s['mean_cross_track_m']:.2f} m")
        lines.append(f"| {r['arch']} | {r['mode']} / {r['state']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
