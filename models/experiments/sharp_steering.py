"""How much of the human's sharp steering a model reproduces, open loop.

    python -m models.experiments.sharp_steering MODEL.pt... --log DIR... [--names ...] [--part val]
        [--threshold 0.4] [--json OUT.json]

Every model steps every log's frames in order, as bidil-eval does (its state mode: --state auto;
the state reset at recording pauses). On the frames where the human's |steering| (normalised)
is above --threshold, the share reproduced is mean |prediction| / mean |human|: 1 steers as hard
as the human there, 0 not at all. Pooled over the logs; the largest |prediction| beside it
(docs/generalisation.md has the table for the ablation's models).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from models.evaluate import evaluate
from models.results import markdown, stamp, write_results

THRESHOLD = 0.4  # normalised steering: 10 degrees of the simulator's 25


def sharp_share(predictions: np.ndarray, truth: np.ndarray, threshold: float = THRESHOLD) -> dict:
    """mean |prediction| / mean |truth| over the frames whose |truth| > threshold."""
    sharp = np.abs(truth) > threshold
    if not sharp.any():
        return {"frames": 0, "share": float("nan"), "human_mean_abs": float("nan"), "model_mean_abs": float("nan"),
                "max_abs": float(np.abs(predictions).max(initial=0.0))}
    human, model = float(np.abs(truth[sharp]).mean()), float(np.abs(predictions[sharp]).mean())
    return {"frames": int(sharp.sum()), "share": round(model / human, 3), "human_mean_abs": round(human, 3),
            "model_mean_abs": round(model, 3), "max_abs": round(float(np.abs(predictions).max()), 3)}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m models.experiments.sharp_steering", description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="+", type=Path)
    p.add_argument("--log", nargs="+", type=Path, required=True)
    p.add_argument("--names", nargs="+")
    p.add_argument("--part", choices=("all", "val"), default="val")
    p.add_argument("--threshold", type=float, default=THRESHOLD)
    p.add_argument("--json", type=Path, help="also write the table here, stamped (never overwritten)")
    a = p.parse_args(argv)
    names = a.names or [m.stem for m in a.models]
    if len(names) != len(a.models):
        p.error("--names needs one name per model")
    if a.json is not None and a.json.exists():
        p.error(f"{a.json} exists; remove it or choose another file")
    started = stamp(argv)
    results = evaluate(a.models, a.log, part=a.part, names=names)
    rows = {}
    for name in names:
        mine = [r for r in results if r.model == name]
        rows[name] = sharp_share(np.concatenate([r.predictions for r in mine]), np.concatenate([r.truth for r in mine]),
                                 a.threshold)
    print(f"open loop, {a.part} part of {len(a.log)} logs: frames where the human's |steering| > {a.threshold:g}")
    print(markdown(["model", "frames", "human mean abs", "model mean abs", "share reproduced", "largest abs prediction"],
                   [[name, r["frames"], r["human_mean_abs"], r["model_mean_abs"], r["share"], r["max_abs"]]
                    for name, r in rows.items()]), end="")
    if a.json:
        write_results(a.json, {"logs": [str(x) for x in a.log], "part": a.part, "threshold": a.threshold,
                               "models": rows}, started)


if __name__ == "__main__":
    main()
