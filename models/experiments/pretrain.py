"""Train the shipped models: the six architectures on the shared lake logs and the 8 public recordings.

    python -m models.experiments.pretrain [--archs cnn_dncp_v2 ...] [--epochs 6] [--lr 3e-4] [--ncps-epochs 0] [--work pretrain-runs]

Each architecture trains in frame mode (every frame from the zero state), bf16 trunk, Adam at
--lr, labels smoothed over 1.5 s, every training frame each epoch; the best epoch by validation
MSE (the last 20% of every recording, raw labels) is kept. A run whose validation MSE stays
within 5% of always predicting 0 learned nothing (at lr 1e-3 the network can die in its first
epoch); it is run again with the next seed, up to 3 times.

With --ncps-epochs N > 0, the NCP architectures also get the two-stage stateful model: the trunk
frozen and the NCPs trained as recurrent networks over runs of 32 x 16 frames with the state
carried (models.train_ncps); of the two, the one with the lower validation MSE ships (the
stateful one with its state kept through each whole segment, as it drives). Leave-one-driver-out
found the stateful one behind its frame twin (docs/training.md), so it is off by default.

The winner is copied to models/pretrained/<arch>.pt with its metrics and loss curve;
models/pretrained/metrics.json records every run and its wall time. Model files name the public
recordings (repository, commit, folder) in their provenance. Nothing else selects: the other
public recordings are kept for independent evaluation.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from models.checkpoint import read_record
from models.dataset import load_recordings, split
from models.nets import ARCHITECTURES
from models.train import train
from models.training_run import TrainConfig, collapsed, paths_for, zero_mse
from models.results import stamp
from models.train_ncps import train_ncps
from recordings.logs.public import TRACKS, found, shared_lake_logs, track_share_weights

PRETRAINED = Path(__file__).resolve().parents[1] / "pretrained"
TRIES = 3
SHARED_LOGS = shared_lake_logs()


def training_logs(tracks=("lake",)) -> list[tuple[str, str]]:
    """(path, track) of the two shared lake logs and the public recordings of `tracks`; all must
    be present."""
    wanted = [r for t in tracks for r in TRACKS[t]]
    public = found(recordings=tuple(wanted))
    missing = [r.repo for r in wanted if r.repo not in {d.repo for d, _ in public}]
    absent = [str(p) for p in SHARED_LOGS if not (p / "driving_log.csv").is_file()]
    if missing or absent:
        raise SystemExit(f"error: training data missing: {', '.join(missing + absent)} "
                         "(see recordings/logs/public.py)")
    track = {r.repo: t for t in tracks for r in TRACKS[t]}
    return [(str(p), "lake") for p in SHARED_LOGS] + [(str(p), track[r.repo]) for r, p in public]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m models.experiments.pretrain", description=__doc__.splitlines()[0])
    p.add_argument("--work", type=Path, default=Path("pretrain-runs"), help="folder for every run's files")
    p.add_argument("--epochs", type=int, default=6, help="frame-mode epochs (every training frame each)")
    p.add_argument("--ncps-epochs", type=int, default=0, help="epochs of the two-stage stateful model (0: none)")
    p.add_argument("--lr", type=float, default=3e-4, help="Adam's learning rate of the frame-mode stage")
    p.add_argument("--archs", nargs="+", default=list(ARCHITECTURES), choices=list(ARCHITECTURES))
    p.add_argument("--tracks", nargs="+", default=["lake"], choices=sorted(TRACKS),
                   help="the public recordings of these tracks, beside the shared lake logs (default lake)")
    p.add_argument("--recovery", action="store_true",
                   help="view-synthesis recovery samples instead of side cameras and pixel shifts (models/recovery.py)")
    p.add_argument("--max-items", type=int, default=0, metavar="N",
                   help="train on a fresh random subset of N frames each epoch (default 0: all), a cut budget")
    p.add_argument("--balance", type=float, default=0.0, metavar="POWER",
                   help="draw large steering more often (bidil-train --balance; default 0: uniform)")
    p.add_argument("--jungle-share", type=float, default=0.0, metavar="S",
                   help="with --tracks lake jungle: draw the jungle recordings' items S of the time "
                        "(bidil-train --log-weight; default 0: as their rows fall)")
    p.add_argument("--seed", type=int, default=0, help="the first seed (a collapsed run retries with the next)")
    p.add_argument("--out", type=Path, default=PRETRAINED,
                   help="where the winners go (default models/pretrained: they ship)")
    a = p.parse_args(argv)
    if a.jungle_share and not (0 < a.jungle_share < 1 and "jungle" in a.tracks and "lake" in a.tracks):
        p.error("--jungle-share needs --tracks lake jungle and a share in (0, 1)")
    tracked = training_logs(a.tracks)
    logs = [q for q, _ in tracked]
    weights = track_share_weights(tracked, "jungle", a.jungle_share) if a.jungle_share else {}
    origin = {"public_recordings": [{"repo": r.repo, "commit": r.commit, "folder": r.folder or ".",
                                     "track": t} for t in a.tracks for r in TRACKS[t]],
              "shared_logs": [p.name for p in SHARED_LOGS], "trained_by": "python -m models.experiments.pretrain"}
    val_zero_mse = zero_mse(split(load_recordings(logs), 0.2)[1])  # for run files that predate val_mse_zero
    a.out.mkdir(parents=True, exist_ok=True)
    summary_path = a.out / "metrics.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    started = stamp(argv)  # each architecture's entry names the commit, date, machine and command that made it
    features: dict = {}
    for arch in a.archs:
        t0 = time.perf_counter()
        for seed in range(a.seed, a.seed + TRIES):  # a collapsed run (it learned nothing) is retried with the next seed
            frame = a.work / f"{arch}_frame{f'_s{seed}' if seed else ''}.pt"
            # an interrupted run continues from its last epoch (bidil-train --resume)
            train(TrainConfig(logs, arch, str(frame), mode="frame", epochs=a.epochs, batch=40, lr=a.lr,
                              precision="auto", smooth_s=1.5, seed=seed, progress=False, extra=origin,
                              recovery=a.recovery, max_items=a.max_items, balance=a.balance, log_weights=weights,
                              resume=paths_for(frame)["resume"].exists()))
            if not collapsed(frame, val_zero_mse):
                break
        else:
            raise SystemExit(f"error: {arch}: {TRIES} runs in a row learned nothing")
        runs = {"frame": {"file": frame, "minutes": round((time.perf_counter() - t0) / 60, 1)}}
        if ARCHITECTURES[arch]["ncps"] and a.ncps_epochs:
            t1 = time.perf_counter()
            stateful = a.work / f"{arch}_stateful.pt"
            trained_now = not stateful.exists()
            if trained_now:
                train_ncps(TrainConfig(logs, arch, str(stateful), mode="sequence", seq_len=32, carry=16,
                                       epochs=a.ncps_epochs, batch=32, lr=1e-3, smooth_s=1.5, init=str(frame),
                                       freeze_trunk=True, progress=False, extra=origin), features)
            runs["stateful"] = {"file": stateful,
                                "minutes": round((time.perf_counter() - t1) / 60, 1) if trained_now else None}
        for run in runs.values():
            rec = read_record(run["file"])
            run.update(val_mse=rec["metrics"]["val_mse"], best_epoch=rec["metrics"]["epoch"],
                       time_unit=rec["time_unit"])
        best = min(runs, key=lambda k: runs[k]["val_mse"])
        src, dst = runs[best]["file"], a.out / f"{arch}.pt"
        shutil.copyfile(src, dst)
        for kind in ("metrics", "plot"):
            if paths_for(src)[kind].exists():
                shutil.copyfile(paths_for(src)[kind], paths_for(dst)[kind])
        summary[arch] = {"shipped": best, "made": started,
                         **{k: {n: v for n, v in r.items() if n != "file"} for k, r in runs.items()}}
        summary_path.write_text(json.dumps(summary, indent=2) + "\n")
        print(f"{arch}: shipped the {best} model (val MSE " + ", ".join(
            f"{k} {r['val_mse']:.5f}" for k, r in runs.items()) + ")", file=sys.stderr, flush=True)
        features.clear()  # the next architecture has its own trunk


if __name__ == "__main__":
    main()
