"""The autonomy table: models driven closed loop in the recorded world (real camera logs) and in
bidil-sim's synthetic world, side by side.

    python -m recordings.experiments.autonomy MODEL.pt... --log DIR... [--part val] [--sim-track lake]

For each model: bidil-replay --closed-loop on every log (pooled autonomy over all of them:
NVIDIA's formula on the summed interventions and elapsed time), and one bidil-sim run of a lap
(distance driven in laps, time off the road). Each run goes through a real bidil-drive with the
model, speaking the simulator's bytes. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from recordings.worlds.recorded.world import INTERVENTION_S


def run_json(cmd: list[str]) -> dict:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {r.stderr.strip().splitlines()[-1:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m recordings.experiments.autonomy", description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="+", type=Path)
    p.add_argument("--log", nargs="+", type=Path, required=True)
    p.add_argument("--part", choices=("all", "val"), default="val")
    p.add_argument("--sim-track", default="lake")
    p.add_argument("--names", nargs="+", help="row names (default: the model files' stems)")
    a = p.parse_args(argv)
    bindir = Path(sys.executable).parent
    names = a.names or [m.stem for m in a.models]
    print(f"| model | recorded world: autonomy | interventions | elapsed s | mean abs offset m | "
          f"bidil-sim {a.sim_track}: laps | off road s |")
    print("|---|---|---|---|---|---|---|")
    for name, model in zip(names, a.models):
        work = Path(tempfile.mkdtemp(prefix="bidil-autonomy-"))
        runs = [run_json([str(bindir / "bidil-replay"), str(log), "--closed-loop", "--model", str(model),
                          "--part", a.part, "--report", str(work / f"replay-{k}")]) for k, log in enumerate(a.log)]
        n = sum(r["interventions"] for r in runs)
        elapsed = sum(r["elapsed_s"] for r in runs)
        offset = sum(r["mean_abs_offset_m"] * r["frames"] for r in runs) / sum(r["frames"] for r in runs)
        sim = run_json([str(bindir / "bidil-sim"), "--track", a.sim_track, "--model", str(model), "--laps", "1",
                        "--report", str(work / "sim")])
        print(f"| {name} | {(1 - n * INTERVENTION_S / elapsed) * 100:.1f}% | {n} | {elapsed:.0f} | {offset:.2f} | "
              f"{sim['distance_laps']:.2f} | {sim['time_off_road_s']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
