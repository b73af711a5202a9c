"""The closed-loop drive's speed: one bidil-replay --closed-loop --model of N frames, wall time
from the command's start (server start included) to its summary, on one core.

    .venv/bin/python tests/bench_closed_loop.py [LOG_DIR] [--frames 1000] [--cores 0]

Runs `taskset -c CORES bidil-replay LOG --closed-loop --model --frames N --threads 1` (client
and server share the core) and prints a table: frames, wall s, frames/s over the whole command,
and the drive's own frames/s from the summary. Default log: ../shared/data/udacity/lake_curves.

`--json OUT.json` also writes the printed tables there with the commit, date, machine and
command (models/results.py).
"""

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from models.results import PrintedTables

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("log", nargs="?", type=Path, default=ROOT.parent / "shared" / "data" / "udacity" / "lake_curves")
    p.add_argument("--frames", type=int, default=1000)
    p.add_argument("--cores", default="0", help="taskset's CPU list (default 0: one core)")
    a = p.parse_args()
    exe = Path(sys.executable).parent / "bidil-replay"
    report = Path(tempfile.mkdtemp()) / "rep"
    cmd = [str(exe), str(a.log), "--closed-loop", "--model", "--frames", str(a.frames), "--threads", "1",
           "--report", str(report)]
    if shutil.which("taskset"):
        cmd = ["taskset", "-c", a.cores, *cmd]
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(r.stderr[-2000:])
    s = json.loads(r.stdout.strip().splitlines()[-1])
    print(f"closed-loop drive of the default model, {a.log.name}, cores {a.cores}")
    print("| frames | wall s (server start and report included) | frames/s, whole command | frames/s, the drive |")
    print("|---|---|---|---|")
    print(f"| {s['frames']} | {wall:.1f} | {s['frames'] / wall:.0f} | {s['frames_per_s']:.0f} |")


if __name__ == "__main__":
    with PrintedTables.from_argv():
        main()
