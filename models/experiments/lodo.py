"""Leave-one-driver-out: train on every driver but one, score on the one left out.

    python -m models.experiments.lodo --work lodo [--folds 4] [--cnn-folds 2] [--epochs 3] [--frames-per-epoch 6000]
                          [--eval-frames 1500] [--seeds 1]

Drivers: the 8 public lake recordings (recordings.logs.public); the two shared lake logs (one more
driver) are always in training. For each fold, trained on the same data with the same budget
(the same number of training frames per epoch, bf16 trunk, labels smoothed over --smooth-s):

- ``stateful``: cnn_dncp_v2 in sequence mode (--seq-len-frame windows, real dt), scored with
  its state kept through the whole held-out recording (reset only at recording pauses), and
  again on every 2nd frame (dt doubled, as a slower simulator would send them);
- ``frame``: its frame-mode twin (every frame from a zero state), scored reset every frame;
- ``stateful_ncps``: the frame twin's trunk frozen and its NCPs retrained as recurrent networks
  over runs of --ncps-seq-len x --ncps-carry frames with the state carried (models.train_ncps),
  scored with the state kept (and at every 2nd frame, and reset every frame);
- ``frame_ncps``, its control: the same NCP training, the same frames and steps, but every frame
  from the zero state, scored reset every frame;
- ``cnn`` (the first --cnn-folds folds), frame mode;
- the authors' six checkpoints (../shared/paper, imported), scored reset every frame, as trained.

Scores against the raw labels of the first --eval-frames rows of the held-out recording:
skill = 1 - MSE / MSE(always 0), TRE and left/straight/right accuracy (models.metrics).
Results go to WORK/results.json as they come (a stopped run resumes where it was) and print as
Markdown tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from models import metrics
from models.checkpoint import load_model
from models.dataset import load_recordings, segments, split
from models.evaluate import predict_segments
from models.policy import DrivePolicy
from models.results import stamp
from models.train import train
from models.training_run import TrainConfig, collapsed, zero_mse

SHARED = Path(__file__).resolve().parents[3] / "shared"
GUARD_TRIES = 3  # --guard: runs of a frame twin before a collapsed one is kept, as models.experiments.pretrain does


def held_out(path: Path, frames: int, every: int = 1):
    """The held-out recording: its first `frames` rows, every `every`-th row of them."""
    (rec,) = load_recordings([path], ("center",))
    rows = np.arange(min(frames, len(rec)))[::every]
    return dataclasses.replace(rec, frame_index=rec.frame_index[rows], steering=rec.steering[rows],
                               speed_mph=rec.speed_mph[rows], t=rec.t[rows])


def score(model: Path, rec, state: str) -> dict:
    net, record = load_model(model)
    with torch.no_grad():
        pred = predict_segments(DrivePolicy(net, record, state), segments(rec, 0, len(rec)), f"{model.stem} ({state})")
    return metrics.all_metrics(pred, rec.steering.astype(np.float64))


def authors_models(work: Path) -> dict[str, Path]:
    """The authors' six checkpoints imported once into WORK/authors (skipped where ../shared lacks them)."""
    from models.checkpoint import save_model
    from models.keras_import import import_keras

    out = {}
    for h5 in sorted((SHARED / "paper" / "checkpoints" / "udacity").glob("*_model-*.h5")):
        arch = h5.name.split("_model-")[0]
        pt = work / "authors" / f"{arch}.pt"
        if not pt.exists():
            net, provenance = import_keras(h5)
            save_model(pt, net, time_unit="frame", provenance=provenance)
        out[f"authors_{arch}"] = pt
    return out


def main(argv=None) -> None:
    from recordings.logs.public import found, shared_lake_logs

    p = argparse.ArgumentParser(prog="python -m models.experiments.lodo", description=__doc__.splitlines()[0])
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--folds", type=int, default=4)
    p.add_argument("--cnn-folds", type=int, default=2)
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--frames-per-epoch", type=int, default=6000)
    p.add_argument("--seq-len", type=int, default=32)
    p.add_argument("--smooth-s", type=float, default=1.5)
    p.add_argument("--eval-frames", type=int, default=1500)
    p.add_argument("--seeds", type=int, default=1, help="seeds of the stateful and frame models per fold")
    p.add_argument("--stateful-carry", type=int, default=1, metavar="N",
                   help="train the stateful model on N consecutive windows with the state carried between them "
                        "(truncated BPTT; its name gets _cN); 1: each window from the zero state")
    p.add_argument("--seed-from", type=int, default=0, help="train seeds --seed-from to --seeds - 1 (another run has the rest)")
    p.add_argument("--end-to-end-seeds", type=int, default=1,
                   help="seeds of the end-to-end stateful model (sequence mode) per fold, at most --seeds")
    p.add_argument("--control-seeds", type=int, default=1, help="seeds of the frame_ncps control, at most --seeds")
    p.add_argument("--ncps-epochs", type=int, default=20, help="epochs of the NCPs over the frozen trunk (0: skip)")
    p.add_argument("--ncps-seq-len", type=int, default=32)
    p.add_argument("--ncps-dropout", type=float, default=None,
                   help="dropout on the frozen trunk's output in the NCP training (default: the trunk's own, 0.5; "
                        "0: none, the first try, whose runs are named *_nodrop)")
    p.add_argument("--ncps-carry", type=int, default=16)
    p.add_argument("--lr", type=float, default=1e-3,
                   help="learning rate of the frame twins (the other models keep 1e-3); runs get _lrX in their name")
    p.add_argument("--guard", action="store_true",
                   help="frame twins as python -m models.experiments.pretrain trains them: a collapsed run (validation MSE within "
                        "5%% of always 0) is run again with seed + 100, up to 3 times (runs named frame_guarded)")
    p.add_argument("--table", action="store_true", help="only print the table of WORK/results.json")
    a = p.parse_args(argv)
    drivers = found()
    if len(drivers) < a.folds + 1:
        raise SystemExit(f"error: {len(drivers)} public recordings found (see recordings/logs/public.py), need {a.folds + 1}")
    shared = [str(p) for p in shared_lake_logs() if p.exists()]
    a.work.mkdir(parents=True, exist_ok=True)
    results_path = a.work / "results.json"
    results = json.loads(results_path.read_text()) if results_path.exists() else {}
    if a.table:
        print(markdown(results, [d.repo for d, _ in drivers[: a.folds]]))
        return
    authors = authors_models(a.work)
    own: dict = {}  # the rows this run makes
    started = stamp(argv)  # each row names the commit, date, machine and command that made it
    budget = {"epochs": a.epochs, "frames_per_epoch": a.frames_per_epoch, "smooth_s": a.smooth_s,
              "eval_frames": a.eval_frames, "seq_len": a.seq_len, "ncps_epochs": a.ncps_epochs,
              "ncps_seq_len": a.ncps_seq_len, "ncps_carry": a.ncps_carry}
    for k, (driver, path) in enumerate(drivers[: a.folds]):
        fold = driver.repo
        results.setdefault(fold, {})
        train_logs = shared + [str(q) for d, q in drivers if d.repo != fold]
        rec, rec2 = held_out(path, a.eval_frames), held_out(path, a.eval_frames, every=2)
        carry = f"_c{a.stateful_carry}" if a.stateful_carry > 1 else ""
        runs = [(f"stateful{carry}_s{s}", "sequence", "cnn_dncp_v2", s, "")
                for s in range(a.seed_from, min(a.seeds, a.end_to_end_seeds))]
        lr_tag = "" if a.lr == 1e-3 else f"_lr{a.lr:g}"
        frame_name = ("frame_guarded" if a.guard else "frame") + lr_tag
        runs += [(f"{frame_name}_s{s}", "frame", "cnn_dncp_v2", s, "") for s in range(a.seed_from, a.seeds)]
        if a.ncps_epochs:
            tag = ("_nodrop" if a.ncps_dropout == 0 else "") + lr_tag
            twin = "frame" + lr_tag
            runs += [(f"stateful_ncps{tag}_s{s}", "sequence", "cnn_dncp_v2", s, f"{twin}_s{s}")
                     for s in range(a.seed_from, a.seeds)]
            runs += [(f"frame_ncps{tag}_s{s}", "frame", "cnn_dncp_v2", s, f"{twin}_s{s}")
                     for s in range(a.seed_from, min(a.seeds, a.control_seeds))]
        runs += [("cnn", "frame", "cnn", 0, "")] if k < a.cnn_folds else []
        features: dict = {}  # the frozen trunks' features, shared by a fold's two NCP trainings
        for name, mode, arch, seed, init in runs:
            if name in results[fold]:
                continue
            out = a.work / fold.replace("/", "+") / f"{name}.pt"
            t0 = time.perf_counter()
            if finished(out, a.ncps_epochs if init else a.epochs):
                pass  # trained to the end by an earlier run whose result was not recorded: score it
            elif init:
                from models.train_ncps import train_ncps

                train_ncps(TrainConfig(train_logs, arch, str(out), mode=mode, seq_len=a.ncps_seq_len,
                                       carry=a.ncps_carry, epochs=a.ncps_epochs, batch=32, lr=1e-3, seed=seed,
                                       smooth_s=a.smooth_s, force=True, init=str(out.with_name(f"{init}.pt")),
                                       freeze_trunk=True, feature_dropout=a.ncps_dropout), features)
            else:
                seq = a.seq_len if mode == "sequence" else 1
                n_carry = a.stateful_carry if mode == "sequence" else 1
                guarded = name.startswith("frame_guarded")
                plain, own_file = out.with_name(f"{name.replace('_guarded', '')}.pt"), out
                val_zero_mse = zero_mse(split(load_recordings(train_logs), 0.2)[1]) if guarded else None
                for attempt in range(GUARD_TRIES if guarded else 1):  # pretrain's guard: retry a collapsed run
                    if guarded and attempt == 0 and finished(plain, a.epochs):
                        out = plain  # the unguarded run of this seed, unless it collapsed
                    else:
                        out = own_file
                        train(TrainConfig(train_logs, arch, str(out), mode=mode, seq_len=seq, stride=seq // 2 or 1,
                                          carry=n_carry, epochs=a.epochs, batch=40 if mode == "frame" else 8,
                                          lr=a.lr if mode == "frame" else 1e-3, seed=seed + 100 * attempt,
                                          precision="bf16",
                                          max_items=a.frames_per_epoch // (seq * n_carry), smooth_s=a.smooth_s,
                                          force=True))
                    if not guarded or not collapsed(out, val_zero_mse):
                        break
            minutes = (time.perf_counter() - t0) / 60
            state = "keep" if mode == "sequence" else "reset"
            row = {"score": score(out, rec, state), "train_minutes": round(minutes, 1), "mode": mode, "arch": arch,
                   "model": str(out)}
            if mode == "sequence":
                row["every_2nd_frame"] = score(out, rec2, state)
                row["reset"] = score(out, rec, "reset")
            results = record(results_path, fold, name, row, budget, own, started)
            print(f"{fold} {name}: skill {row['score']['skill']:.3f} ({minutes:.1f} min)", file=sys.stderr, flush=True)
        for name, pt in authors.items():
            if name not in results[fold]:
                results = record(results_path, fold, name, {"score": score(pt, rec, "reset")}, budget, own,
                                 started)
    print(markdown(results, [d.repo for d, _ in drivers[: a.folds]]))


LABELS = {"frame": "cnn_dncp_v2 frame twin, reset every frame",
          "frame_guarded": "cnn_dncp_v2 frame twin with pretrain's guard (a collapsed run retried), reset",
          "stateful_ncps": "cnn_dncp_v2 two-stage stateful (NCPs over the frame twin's frozen trunk), state kept",
          "frame_ncps": "cnn_dncp_v2 two-stage control (the same NCP training, every frame from zero), reset",
          "stateful_ncps_nodrop": "cnn_dncp_v2 two-stage stateful, no dropout on the trunk output, state kept",
          "frame_ncps_nodrop": "cnn_dncp_v2 two-stage control, no dropout on the trunk output, reset",
          "stateful": "cnn_dncp_v2 end-to-end sequence mode (32-frame windows), state kept",
          "stateful_c8": "cnn_dncp_v2 end-to-end sequence mode, 8 windows carried, state kept",
          "cnn": "cnn, frame mode"}
VARIANTS = {"every_2nd_frame": "  the same, every 2nd frame (dt doubled)", "reset": "  the same, reset every frame"}


def finished(model: Path, epochs: int) -> bool:
    """Whether `model`'s training ran all `epochs` (its metrics.csv has a row for each)."""
    metrics_csv = model.with_suffix(".metrics.csv")
    return model.exists() and metrics_csv.exists() and len(metrics_csv.read_text().splitlines()) - 1 >= epochs


def update_results(path: Path, update) -> dict:
    """Read the results file `path` under a lock, apply `update` (a function of the dict) and
    write it back in one rename, so that runs sharing a work folder keep what the others wrote."""
    import fcntl

    with open(path.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        results = json.loads(path.read_text()) if path.exists() else {}
        update(results)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(results, indent=1))
        tmp.replace(path)
    return results


def record(path: Path, fold: str, name: str, row: dict, budget: dict, own: dict,
           made: dict | None = None) -> dict:
    """Add one result to WORK/results.json (two runs may share a work folder: other seeds, other
    models), with `made` (models.results.stamp of the run: its commit, date, machine
    and command). `own` holds every row this run made, written again each time, so no other writer can
    drop one."""
    own.setdefault(fold, {})[name] = {**row, "budget": budget, **({"made": made} if made else {})}

    def add(results: dict) -> None:
        for f, rows in own.items():
            results.setdefault(f, {}).update(rows)
        results["_budget"] = budget

    return update_results(path, add)


def markdown(results: dict, folds: list[str]) -> str:
    """Skill per fold and the mean; a model with several seeds gets one row per seed and a row
    with the mean and spread (min to max) of the seeds' fold means."""
    def split_seed(n: str) -> tuple[str, str]:
        base, _, seed = n.rpartition("_s")
        return (base, seed) if seed.isdigit() else (n, "")

    def label_of(base: str) -> str:
        core, _, lr = base.partition("_lr")
        return LABELS.get(core, core) + (f", lr {lr}" if lr else "")

    order = list(LABELS)
    core = lambda n: split_seed(n)[0].partition("_lr")[0]  # noqa: E731
    names = sorted({n for f in folds for n in results.get(f, {})},
                   key=lambda n: (n.startswith("authors"), order.index(core(n)) if core(n) in order else len(order), n))
    lines = ["| model | " + " | ".join(f.split("/")[0] for f in folds) + " | mean |",
             "|---|" + "---|" * (len(folds) + 1)]

    def row(label: str, cells: list) -> str:
        got = [c for c in cells if c is not None]
        mean = f"{np.mean(got):+.1%} ({len(got)} folds)" if got else ""
        return f"| {label} | " + " | ".join("" if c is None else f"{c:+.1%}" for c in cells) + f" | {mean} |"

    seeds: dict[str, list[str]] = {}
    for n in names:
        base, seed = split_seed(n)
        label = (n.replace("authors_", "the authors' ") + ", reset every frame" if n.startswith("authors")
                 else label_of(base))
        label += f", seed {seed}" if seed else ""
        rows = [results[f].get(n) for f in folds]
        lines.append(row(label, [r["score"]["skill"] if r else None for r in rows]))
        for key, text in VARIANTS.items():
            if any(r and key in r for r in rows):
                lines.append(row(text, [r[key]["skill"] if r and key in r else None for r in rows]))
        if seed:
            seeds.setdefault(base, []).append(seed)
    for base, got in seeds.items():
        both = [f for f in folds if all(f"{base}_s{s}" in results.get(f, {}) for s in got)]
        if len(got) > 1 and both:
            means = [float(np.mean([results[f][f"{base}_s{s}"]["score"]["skill"] for f in both])) for s in got]
            lines.append(f"| {label_of(base)}: {len(got)} seeds, mean over the folds that have all "
                         f"({', '.join(f.split('/')[0] for f in both)}) |" + " |" * len(folds)
                         + f" {np.mean(means):+.1%} (seeds {', '.join(f'{m:+.1%}' for m in means)}) |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
