"""bidil-eval: replay logs in order through models, stateful by default, and compare them.

    bidil-eval MODEL.pt... --log DIR... [--state keep|reset] [--part all|val] [--report DIR]

Prints a Markdown table of model x log: MSE, MAE, MSE relative to the first model, and
skill = 1 - MSE / MSE(always 0). The always-zero predictor has its own row, so a model that
only learned to drive straight is plain to see (skill near 0). Writes the table as CSV and an
actual-vs-predicted plot per log.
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

from models.checkpoint import ModelFileError, load_model
from models.dataset import DEFAULT_COMMA_SCALE_DEG, Segment, load_recordings, segments, val_start
from models.policy import STATE_MODES, DrivePolicy

ZERO = "always 0"


@dataclass
class Result:
    model: str
    log: str
    mse: float
    mae: float
    predictions: np.ndarray
    truth: np.ndarray


def predict_segments(policy: DrivePolicy, segs: list[Segment], desc: str) -> np.ndarray:
    """Steering for every row of the segments, in order; the state is reset at each gap, as a
    new connection resets it, and carried within a segment (or reset per frame in reset mode)."""
    out = []
    with tqdm(total=sum(map(len, segs)), desc=desc, unit="frame", leave=False, file=sys.stderr) as bar:
        for seg in segs:
            rec = seg.recording
            policy.reset()
            frames = rec.cameras["center"]
            for r in range(seg.lo, seg.hi):
                elapsed = None if r == seg.lo else float(rec.t[r] - rec.t[r - 1])
                out.append(policy.step(np.asarray(frames[int(rec.frame_index[r])]), elapsed))
                bar.update()
    return np.array(out, dtype=np.float64)


def evaluate(models: list[Path], logs: list[Path], state: str = "auto", part: str = "all",
             val_frac: float = 0.2, comma_scale_deg: float = DEFAULT_COMMA_SCALE_DEG,
             names: list[str] | None = None) -> list[Result]:
    """Every model on every log; the first rows per log are the always-zero predictor."""
    recordings = load_recordings(logs, ("center",), comma_scale_deg)
    loaded = []
    for m in models:
        net, rec = load_model(m)
        loaded.append((net, rec))
    names = names or [m.stem for m in models]
    results = []
    for r in recordings:
        lo = val_start(r, val_frac) if part == "val" else 0
        segs = segments(r, lo, len(r))
        truth = np.concatenate([r.steering[s.lo:s.hi] for s in segs]).astype(np.float64)
        results.append(Result(ZERO, r.name, float(np.mean(truth ** 2)), float(np.mean(np.abs(truth))),
                              np.zeros_like(truth), truth))
        for name, (net, mrec) in zip(names, loaded):
            if mrec["preprocess"]["name"] != r.spec["name"]:
                raise ValueError(f"{name} expects {mrec['preprocess']['name']} frames, {r.name} gives {r.spec['name']}")
            with torch.no_grad():
                pred = predict_segments(DrivePolicy(net, mrec, state), segs, f"{name} on {r.name}")
            err = pred - truth
            results.append(Result(name, r.name, float(np.mean(err ** 2)), float(np.mean(np.abs(err))), pred, truth))
    return results


def table_rows(results: list[Result]) -> list[dict]:
    """Rows with MSE, MAE, % of the first model's MSE on the same log, and skill."""
    rows = []
    for log in dict.fromkeys(r.log for r in results):
        group = [r for r in results if r.log == log]
        zero = next(r for r in group if r.model == ZERO)
        first = next((r for r in group if r.model != ZERO), zero)
        for r in group:
            rows.append({"model": r.model, "log": log, "frames": len(r.truth), "mse": r.mse, "mae": r.mae,
                         "vs_first_pct": 100.0 * (r.mse / first.mse - 1.0) if first.mse > 0 else float("nan"),
                         "skill": 1.0 - r.mse / zero.mse if zero.mse > 0 else float("nan")})
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| model | log | frames | MSE | MAE | MSE vs first | skill |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['model']} | {r['log']} | {r['frames']} | {r['mse']:.5f} | {r['mae']:.4f} | "
                     f"{r['vs_first_pct']:+.1f}% | {r['skill']:.3f} |")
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
        group = [r for r in results if r.log == log and r.model != ZERO]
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
    a = p.parse_args(argv)
    try:
        if a.report and a.report.exists() and any(a.report.iterdir()):
            raise ValueError(f"{a.report} is not empty; choose another --report folder")
        results = evaluate(a.models, a.log, a.state, a.part, a.val_frac, a.comma_scale_deg)
    except (ModelFileError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2)
    rows = table_rows(results)
    print(markdown(rows))
    if a.report:
        write_report(a.report, rows, results)
        print(f"\nwrote {a.report}/eval.csv, eval.md and one plot per log", file=sys.stderr)


if __name__ == "__main__":
    main()
