"""Does a model steer the same road the same way at 10 and at 60 frames per second?

    python -m recordings.experiments.frame_rates MODEL.pt... --log LOG... [--seconds 30] [--json F]

Each model drives each log's first `seconds` of simulated time closed loop in the recorded world
(every frame at the server's 9 mph, the road rule), once at 10 fps and once at 60 fps, through a
real bidil-drive told the frame period (--fixed-dt). Per drive: the mean |steering difference|
(normalised) between the two rates at the 10 fps drive's times, each rate's departures and its
steering change per second (normalised units a second: how much the wheel moves). A model that
keeps its LTC state ages it by the elapsed time; one served every frame from zero answers each
frame alone, so at 60 fps it sees six frames where it saw one and steers six times as often.
tests/test_stateful_fps.py holds the shipped default to it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

RATES = (10.0, 60.0)


def drive_at(model: Path, log: Path, fps: float, seconds: float):
    """`model` driving `log`'s first `seconds` at `fps`: the RecordedWorld, driven."""
    from recordings.replay import closed_loop_replay, drive_server
    from recordings.worlds.recorded.world import RecordedWorld

    world = RecordedWorld.from_dir(log, fps=fps, frames=int(seconds * fps))
    with drive_server([str(model), "--fixed-dt", f"{1 / fps:.6f}", "--threads", "1"]) as server:
        closed_loop_replay(world, server.url, progress=False)
    return world


def compare_rates(model: Path, log: Path, seconds: float = 30.0) -> dict:
    """The two drives of `model` on `log` (RATES) and how they differ."""
    slow, fast = (drive_at(model, log, fps, seconds) for fps in RATES)
    t_slow = np.array([r.time_s for r in slow.rows])
    t_fast = np.array([r.time_s for r in fast.rows])
    steer_fast = np.interp(t_slow, t_fast, [r.steering for r in fast.rows])
    diff = float(np.abs(steer_fast - np.array([r.steering for r in slow.rows])).mean())
    out = {"model": str(model), "log": str(log), "seconds": seconds, "mean_abs_steering_difference": round(diff, 4),
           "driven_m": {}}
    for fps, world in zip(RATES, (slow, fast)):
        s = world.summary()
        out[f"{fps:g}_fps"] = {k: s[k] for k in ("autonomy_pct", "interventions", "steering_change_per_s")}
        out["driven_m"][f"{fps:g}_fps"] = round(world.driven_m(), 1)
    return out


def table(rows: list[dict], names: dict[str, str]) -> str:
    """One row per model, its logs' figures side by side ("a / b", in the order driven)."""
    from models.results import markdown

    by_model: dict[str, list[dict]] = {}
    for r in rows:
        by_model.setdefault(r["model"], []).append(r)
    joined = lambda rs, f: " / ".join(f(r) for r in rs)  # noqa: E731
    return markdown(["model", "steering difference, 10 against 60 fps", "steering change a second: 10 fps", "60 fps",
                     "departures: 10 fps", "60 fps"],
                    [[names[m], joined(rs, lambda r: f"{r['mean_abs_steering_difference']:.4f}"),
                      *(joined(rs, lambda r, f=f: f"{r[f'{f:g}_fps']['steering_change_per_s']:.3f}") for f in RATES),
                      *(joined(rs, lambda r, f=f: str(r[f"{f:g}_fps"]["interventions"])) for f in RATES)]
                     for m, rs in by_model.items()])


def main(argv: list[str] | None = None) -> None:
    from models.results import stamp, write_results

    p = argparse.ArgumentParser(prog="python -m recordings.experiments.frame_rates", description=__doc__.split("\n\n")[0])
    p.add_argument("models", nargs="+", type=Path)
    p.add_argument("--names", nargs="+", help="row names (default: the model files' stems)")
    p.add_argument("--log", nargs="+", type=Path, required=True, help="recording folders (driving_log.csv)")
    p.add_argument("--seconds", type=float, default=30.0, help="simulated seconds of each log driven (default 30)")
    p.add_argument("--json", type=Path, help="write the rows here, stamped (never overwritten)")
    a = p.parse_args(argv)
    names = a.names or [m.stem for m in a.models]
    if len(names) != len(a.models):
        p.error("--names needs one name per model")
    missing = [str(x) for x in [*a.models, *(log / "driving_log.csv" for log in a.log)] if not x.is_file()]
    if missing:
        p.error(f"no such file: {', '.join(missing)}")
    if a.json and a.json.exists():
        p.error(f"{a.json} exists; remove it or choose another file")
    if not a.seconds > 0:
        p.error("--seconds must be > 0")
    started = stamp(argv)
    rows = []
    for model in a.models:
        for log in a.log:
            rows.append(compare_rates(model, log, a.seconds))
            print(f"{model} on {log}: done", file=sys.stderr)
    print(f"logs: {' / '.join(str(log) for log in a.log)}")
    print(table(rows, {str(m): n for m, n in zip(a.models, names)}), end="")
    if a.json:
        write_results(a.json, {"names": dict(zip(names, map(str, a.models))), "rows": rows}, started)


if __name__ == "__main__":
    main()
