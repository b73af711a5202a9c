"""Train the shipped default models: every architecture in both modes, keep the better by validation.

    python -m models.pretrain ../shared/data/udacity/lake_curves ../shared/data/udacity/lake_recover

Each architecture is trained in frame mode and in sequence mode with bidil-train's defaults
(10 epochs, batch 40, Adam 1e-4, last 20% of each log held out). Both are then replayed
through the held-out part of every log the way the server drives them (bidil-eval, state mode
auto: frame models reset per frame, sequence models keep their state), and the mode with the
lower mean MSE is copied to models/pretrained/<arch>.pt with its metrics and loss curve;
models/pretrained/metrics.json records both modes' figures.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from models.checkpoint import read_record
from models.evaluate import evaluate
from models.nets import ARCHITECTURES
from models.train import MODES, TrainConfig, paths_for, train

PRETRAINED = Path(__file__).resolve().parent / "pretrained"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("logs", nargs="+")
    p.add_argument("--work", type=Path, default=Path("pretrain-runs"), help="folder for every run's files")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--archs", nargs="+", default=list(ARCHITECTURES))
    a = p.parse_args(argv)
    PRETRAINED.mkdir(exist_ok=True)
    summary = json.loads((PRETRAINED / "metrics.json").read_text()) if (PRETRAINED / "metrics.json").exists() else {}
    for arch in a.archs:
        runs = {}
        for mode in MODES:
            out = a.work / f"{arch}_{mode}.pt"
            t0 = time.perf_counter()
            if not out.exists():
                # sequence windows are 16x the frames of a frame-mode epoch: bf16 autocast for the CNN
                # trunk halves that on CPUs with AMX (the LTC stays float32; provenance records it)
                train(TrainConfig(logs=a.logs, arch=arch, out=str(out), mode=mode, epochs=a.epochs, progress=False,
                                  precision="bf16" if mode == "sequence" else "fp32"))
            rec = read_record(out)
            replayed = evaluate([out], a.logs, state="auto", part="val")
            runs[mode] = {"window_val_mse": rec["metrics"]["val_mse"], "best_epoch": rec["metrics"]["epoch"],
                          "replay_val_mse": {r.log: r.mse for r in replayed if r.model == out.stem},
                          "seconds": round(time.perf_counter() - t0, 1), "file": out}
            runs[mode]["replay_val_mse_mean"] = sum(runs[mode]["replay_val_mse"].values()) / len(a.logs)
            print(f"{arch} {mode}: replayed val MSE {runs[mode]['replay_val_mse_mean']:.5f}", file=sys.stderr,
                  flush=True)
        best = min(MODES, key=lambda m: runs[m]["replay_val_mse_mean"])
        src = runs[best]["file"]
        dst = PRETRAINED / f"{arch}.pt"
        shutil.copyfile(src, dst)
        for kind in ("metrics", "plot"):
            shutil.copyfile(paths_for(src)[kind], paths_for(dst)[kind])
        summary[arch] = {"chosen_mode": best, **{m: {k: v for k, v in r.items() if k != "file"} for m, r in runs.items()}}
        (PRETRAINED / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(f"{arch}: shipped the {best}-mode model", file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
