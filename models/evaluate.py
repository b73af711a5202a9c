"""bidil-eval: replay logs in order through models, stateful by default, and compare them.

    bidil-eval MODEL.pt... --log DIR... [--state keep|reset] [--part all|val] [--report DIR]
               [--perturb gaussian:0.1 brightness:-0.3 blur:2 ...] [--seed N]

Prints a Markdown table of model x log (x perturbation): MSE, MAE, MSE relative to the first
model, skill = 1 - MSE / MSE(always 0), thresholded relative error and left/straight/right
accuracy (models.metrics). The always-zero predictor has its own row, so a model that only
learned to drive straight is plain to see (skill near 0). With --perturb every model also sees
each log's frames perturbed (models.perturb), seeded: every model gets the same noise. Writes
the table as CSV and an actual-vs-predicted plot per log.
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from models import metrics
from models.checkpoint import ModelFileError, load_model
from models.dataset import DEFAULT_COMMA_SCALE_DEG, Segment, load_recordings, segments
from models.perturb import Perturbation, parse_perturbation
from models.preprocess import UDACITY_YUV, is_udacity
from models.policy import STATE_MODES, DrivePolicy
from models.threads import add_threads_argument, use_step_threads
from recordings.logs.segments import val_start

ZERO = "always 0"
POOLED = "all (pooled)"  # the log name of the rows that pool every log's frames


@dataclass
class Result:
    model: str
    log: str
    predictions: np.ndarray
    truth: np.ndarray
    perturb: str = "none"

    @property
    def mse(self) -> float:
        return metrics.mse(self.predictions, self.truth)

    @property
    def mae(self) -> float:
        return metrics.mae(self.predictions, self.truth)


def predict_segments(policy: DrivePolicy, segs: list[Segment], desc: str, perturb: Perturbation | None = None,
                     rng: np.random.Generator | None = None) -> np.ndarray:
    """Steering for every row of the segments, in order; the state is reset at each gap, as a
    new connection resets it, and carried within a segment (or reset per frame in reset mode).
    With `perturb`, each camera frame is perturbed first (noise drawn from `rng`)."""
    out = []
    with tqdm(total=sum(map(len, segs)), desc=desc, unit="frame", leave=False, file=sys.stderr) as bar:
        for seg in segs:
            rec = seg.recording
            policy.reset()
            frames = rec.cameras["center"]
            for r in range(seg.lo, seg.hi):
                elapsed = None if r == seg.lo else float(rec.t[r] - rec.t[r - 1])
                frame = np.asarray(frames[int(rec.frame_index[r])])
                if perturb is not None:
                    frame = perturb.apply(frame, rng)
                out.append(policy.step(frame, elapsed))
                bar.update()
    return np.array(out, dtype=np.float64)


def cut_every(segs: list[Segment], frames: int) -> list[Segment]:
    """The segments cut every `frames` rows (0: as they are): the state restarts at each cut, a
    test of whether a carried state drifts over a long drive."""
    if frames <= 0:
        return segs
    return [Segment(s.recording, lo, min(s.hi, lo + frames)) for s in segs for lo in range(s.lo, s.hi, frames)]


def evaluate(models: list[Path], logs: list[Path], state: str = "auto", part: str = "all",
             val_frac: float = 0.2, comma_scale_deg: float = DEFAULT_COMMA_SCALE_DEG,
             names: list[str] | None = None, perturbations: list[Perturbation] = (),
             seed: int = 0, reset_every: int = 0) -> list[Result]:
    """Every model on every log, clean and under each perturbation; the first row per log is
    the always-zero predictor. Perturbation noise is seeded by (seed, log, perturbation), so
    every model sees the same perturbed frames."""
    loaded = [load_model(m) for m in models]  # a bad model file is refused before any log is decoded
    crops = {rec["preprocess"]["name"]: rec["preprocess"] for _, rec in loaded if is_udacity(rec["preprocess"])}
    by_crop = {name: load_recordings(logs, ("center",), comma_scale_deg, spec=spec)  # each model fed as trained
               for name, spec in (crops or {UDACITY_YUV["name"]: UDACITY_YUV}).items()}
    recordings = next(iter(by_crop.values()))  # the labels and segments are the same in each
    names = names or [m.stem for m in models]
    results = []
    for i, r in enumerate(recordings):
        lo = val_start(r, val_frac) if part == "val" else 0
        segs = cut_every(segments(r, lo, len(r)), reset_every)
        truth = np.concatenate([r.steering[s.lo:s.hi] for s in segs]).astype(np.float64)
        results.append(Result(ZERO, r.name, np.zeros_like(truth), truth))
        for k, pert in enumerate([None, *perturbations]):
            for name, (net, mrec) in zip(names, loaded):
                fed = by_crop.get(mrec["preprocess"]["name"], recordings)[i]
                if mrec["preprocess"]["name"] != fed.spec["name"]:
                    raise ValueError(f"{name} expects {mrec['preprocess']['name']} frames, {r.name} gives "
                                     f"{fed.spec['name']}")
                rng = np.random.default_rng([seed, i, k])
                label = "none" if pert is None else pert.name
                with torch.no_grad():
                    pred = predict_segments(DrivePolicy(net, mrec, state), [Segment(fed, x.lo, x.hi) for x in segs],
                                            f"{name} on {r.name} ({label})", pert, rng)
                results.append(Result(name, r.name, pred, truth, label))
    return results


def pooled(results: list[Result]) -> list[Result]:
    """With several logs, each (model, perturbation) over all their frames together (log POOLED)."""
    logs = list(dict.fromkeys(r.log for r in results))
    if len(logs) < 2:
        return []
    out = []
    for model, perturb in dict.fromkeys((r.model, r.perturb) for r in results):
        group = [r for r in results if (r.model, r.perturb) == (model, perturb)]
        if len(group) == len(logs):
            out.append(Result(model, POOLED, np.concatenate([g.predictions for g in group]),
                              np.concatenate([g.truth for g in group]), perturb))
    return out


def table_rows(results: list[Result]) -> list[dict]:
    """Rows with the metrics of models.metrics and % of the first model's MSE on the same log
    under the same perturbation; with several logs, then the same over all of them pooled."""
    rows = []
    results = results + pooled(results)
    for log in dict.fromkeys(r.log for r in results):
        group = [r for r in results if r.log == log]
        zero = next(r for r in group if r.model == ZERO)
        for r in group:
            first = next((g for g in group if g.model != ZERO and g.perturb == r.perturb), zero)
            m = metrics.all_metrics(r.predictions, r.truth)
            rows.append({"model": r.model, "log": log, "perturb": r.perturb, "frames": len(r.truth),
                         "mse": m["mse"], "mae": m["mae"],
                         "vs_first_pct": 100.0 * (r.mse / first.mse - 1.0) if first.mse > 0 else float("nan"),
                         "skill": m["skill"], "tre": m["tre"], "quantised_acc": m["quantised_acc"]})
    return rows


def markdown(rows: list[dict]) -> str:
    lines = [f"| model | log | perturb | frames | MSE | MAE | MSE vs first | skill | TRE (alpha {metrics.TRE_ALPHA:g}) "
             f"| L/S/R acc (band {metrics.STRAIGHT_BAND:g}) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['model']} | {r['log']} | {r['perturb']} | {r['frames']} | {r['mse']:.5f} | {r['mae']:.4f} | "
                     f"{r['vs_first_pct']:+.1f}% | {r['skill']:.3f} | {r['tre']:.3f} | {r['quantised_acc']:.3f} |")
    return "\n".join(lines)


def write_report(report: Path, rows: list[dict], results: list[Result]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    report.mkdir(parents=True, exist_ok=True)
    with open(report / "eval.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (report / "eval.md").write_text(markdown(rows) + "\n")
    for log in dict.fromkeys(r.log for r in results):
        group = [r for r in results if r.log == log and r.model != ZERO and r.perturb == "none"]
        fig, ax = plt.subplots(figsize=(11, 3.8), dpi=100)
        ax.plot(group[0].truth if group else [], color="#222", lw=1.6, label="recorded")
        for r in group:
            ax.plot(r.predictions, lw=0.9, label=f"{r.model} (MSE {r.mse:.4f})")
        ax.set_xlabel("frame")
        ax.set_ylabel("steering (normalised)")
        ax.set_title(f"{log}: actual vs predicted")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2, loc="upper right")
        fig.tight_layout()
        fig.savefig(report / f"{log}.png")
        plt.close(fig)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="bidil-eval", fromfile_prefix_chars="@", description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="+", type=Path)
    p.add_argument("--log", nargs="+", type=Path, required=True, help="recordings or comma.ai files")
    p.add_argument("--state", choices=STATE_MODES, default="auto",
                   help="auto (default): keep for models trained with state, reset for per-frame models")
    p.add_argument("--part", choices=("all", "val"), default="all",
                   help="val: only the held-out last --val-frac of each log, as bidil-train splits it")
    p.add_argument("--val-frac", type=float, default=0.2)
    p.add_argument("--comma-scale-deg", type=float, default=DEFAULT_COMMA_SCALE_DEG)
    p.add_argument("--report", type=Path, help="folder for eval.csv, eval.md and the plots")
    p.add_argument("--perturb", nargs="+", default=[], metavar="KIND:X",
                   help="also evaluate under these camera perturbations: gaussian:VAR (on [0, 1] images), "
                        "brightness:DELTA, blur:SIGMA (pixels), gamma:G, jpeg:QUALITY")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbation noise (default 0)")
    p.add_argument("--reset-every", type=int, default=0, metavar="N",
                   help="also reset the state every N frames (default 0: only at recording pauses); a stateful "
                        "model that scores the same for every N does not drift")
    add_threads_argument(p)
    a = p.parse_args(argv)
    try:
        perturbations = [parse_perturbation(t) for t in a.perturb]
        threads = use_step_threads(a.threads)
        if a.report and a.report.exists() and any(a.report.iterdir()):
            raise ValueError(f"{a.report} is not empty; choose another --report folder")
        results = evaluate(a.models, a.log, a.state, a.part, a.val_frac, a.comma_scale_deg,
                           perturbations=perturbations, seed=a.seed, reset_every=a.reset_every)
    except (ModelFileError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2)
    rows = table_rows(results)
    print(f"bidil-eval: stepped frame by frame on {threads} CPU thread{'' if threads == 1 else 's'}", file=sys.stderr)
    print(markdown(rows))
    if a.report:
        write_report(a.report, rows, results)
        print(f"\nwrote {a.report}/eval.csv, eval.md and one plot per log", file=sys.stderr)


if __name__ == "__main__":
    main()
