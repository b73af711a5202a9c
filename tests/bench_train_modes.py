"""What a user's training run costs: bidil-train's wall time per mode (a script that prints a table;
not a test).

    .venv/bin/python tests/bench_train_modes.py [--epochs 10] [LOG_DIR ...]

Runs `bidil-train LOGS --arch cnn_dncp_v2 --epochs N --out DIR/MODE.pt --mode MODE [--precision P]`
for frame mode (the paper's), sequence mode at float32 and sequence mode at --precision bf16, one
after the other, each under its own wall clock, and prints per mode: the wall seconds of the
command (imports and data loading included), the training seconds and the median frames/s from its
`metrics.csv`, and its best validation MSE. Default logs: ../shared/data/udacity/lake_curves and
lake_recover. The bf16 row is left out where the CPU has no native bfloat16 (there bidil-train
warns that it is emulated).

`--json OUT.json` also writes the printed table there with the commit, date, machine and command
(models/results.py).
"""

from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from models.results import PrintedTables
from models.training_run import native_bf16

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "udacity"
MODES = [("frame (the paper)", ["--mode", "frame"]),
         ("sequence, float32", ["--mode", "sequence"]),
         ("sequence, --precision bf16", ["--mode", "sequence", "--precision", "bf16"])]


def run_mode(logs: list[Path], args: list[str], epochs: int, work: Path, name: str) -> dict:
    """One bidil-train run: wall s, training s (sum of its epochs), median frames/s, best val MSE."""
    out = work / f"{name}.pt"
    exe = Path(sys.executable).parent / "bidil-train"
    cmd = [str(exe), *map(str, logs), "--arch", "cnn_dncp_v2", "--epochs", str(epochs), "--out", str(out), *args]
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    rows = list(csv.DictReader(out.with_suffix(".metrics.csv").open()))
    return {"wall": wall, "train": sum(float(x["seconds"]) for x in rows),
            "fps": statistics.median(float(x["train_frames_per_s"]) for x in rows),
            "val": min(float(x["val_mse"]) for x in rows)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("logs", nargs="*", type=Path, default=[SHARED / "lake_curves", SHARED / "lake_recover"])
    p.add_argument("--epochs", type=int, default=10)
    a = p.parse_args()
    missing = [x for x in a.logs if not (x / "driving_log.csv").is_file()]
    if missing:
        raise SystemExit(f"no driving_log.csv in {', '.join(map(str, missing))}")
    modes = [m for m in MODES if "bf16" not in m[1] or native_bf16("cpu")]
    work = Path(tempfile.mkdtemp(prefix="bench-modes-"))
    print(f"bidil-train cnn_dncp_v2, {a.epochs} epochs over {', '.join(x.name for x in a.logs)}, one run a mode, "
          f"torch's threads ({torch.get_num_threads()})")
    print("| mode | wall s | training s | median frames/s | best val MSE |")
    print("|---|---|---|---|---|")
    for k, (label, args) in enumerate(modes):
        m = run_mode(a.logs, args, a.epochs, work, f"mode{k}")
        print(f"| {label} | {m['wall']:.1f} | {m['train']:.1f} | {m['fps']:.0f} | {m['val']:.5f} |", flush=True)


if __name__ == "__main__":
    with PrintedTables.from_argv():
        main()
