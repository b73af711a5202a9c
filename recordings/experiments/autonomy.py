"""The autonomy table: models driven closed loop in the recorded world of real camera logs, at
the server's set speed and at the recorded speed, with road-relative and path-relative
interventions.

    python -m recordings.experiments.autonomy MODEL.pt... --log DIR... [--part val] [--frames 400]
                                              [--track lake|jungle] [--names ...] [--json OUT.json]

For each model, one bidil-drive (told the simulated frame period) drives every log's recorded
world twice: speed from the server's throttle (bidil-drive's default 9 mph) and the recorded
speed. Pooled over the logs: autonomy (NVIDIA's formula on the summed interventions and elapsed
time), interventions charged where the car would leave the road, the 1 m-from-the-path count
beside it, and the mean |offset from the estimated centre line|. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from recordings.worlds.recorded.world import INTERVENTION_S


def drive_logs(model: Path, logs: list[Path], part: str, frames: int | None, speed_modes=("server", "recorded"),
               val_frac: float = 0.2, track: str = "lake") -> dict[str, list[dict]]:
    """speed mode -> the summaries of `model` driving each log's recorded world (`track`'s road)."""
    from recordings.replay import closed_loop_replay, drive_server, recorded_world
    from recordings.worlds.recorded.road import ROADS

    out: dict[str, list[dict]] = {m: [] for m in speed_modes}
    worlds = {(m, log): recorded_world(log, frames, val_frac if part == "val" else None, speed_mode=m,
                                       road=ROADS[track]) for m in speed_modes for log in logs}
    fps = {round(w.fps, 3) for w in worlds.values()}
    for rate in sorted(fps):  # one server per frame period: it is told the simulated time
        with drive_server([str(model), "--fixed-dt", f"{1 / rate:.6f}", "--threads", "1"]) as server:
            for (mode, log), world in worlds.items():
                if round(world.fps, 3) == rate:
                    world, _ = closed_loop_replay(world, server.url, progress=False)
                    out[mode].append(world.summary())
    return out


def pooled(runs: list[dict]) -> dict:
    n = sum(r["interventions"] for r in runs)
    n_path = sum(r["interventions_path"] for r in runs)
    elapsed = sum(r["elapsed_s"] for r in runs)
    frames = sum(r["frames"] for r in runs)
    return {"autonomy_pct": round((1 - n * INTERVENTION_S / elapsed) * 100, 1), "interventions": n,
            "interventions_path": n_path, "elapsed_s": round(elapsed, 1), "frames": frames,
            "mean_abs_centre_offset_m": round(sum(r["mean_abs_centre_offset_m"] * r["frames"] for r in runs) / frames, 2),
            "mean_speed_mph": round(sum(r["mean_speed_mph"] * r["frames"] for r in runs) / frames, 1)}


def main(argv=None) -> None:
    from tqdm import tqdm

    p = argparse.ArgumentParser(prog="python -m recordings.experiments.autonomy", description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="+", type=Path)
    p.add_argument("--log", nargs="+", type=Path, required=True)
    p.add_argument("--part", choices=("all", "val"), default="val")
    p.add_argument("--frames", type=int, help="frames driven per log and speed at most")
    p.add_argument("--track", choices=("lake", "jungle"), default="lake", help="the Udacity track the logs are of")
    p.add_argument("--names", nargs="+", help="row names (default: the model files' stems)")
    p.add_argument("--json", type=Path, help="write every run's summary here")
    a = p.parse_args(argv)
    names = a.names or [m.stem for m in a.models]
    if len(names) != len(a.models):
        p.error("--names needs one name per model")
    print("| model | set speed: autonomy | interventions (road) | at 1 m from the path | mean abs centre offset m | "
          "recorded speed: autonomy | interventions (road) | at 1 m from the path | mean abs centre offset m |")
    print("|---|---|---|---|---|---|---|---|---|")
    every = {}
    for name, model in tqdm(list(zip(names, a.models)), desc="models", unit="model", file=sys.stderr):
        runs = drive_logs(model, a.log, a.part, a.frames, track=a.track)
        every[name] = runs
        cells = []
        for mode in ("server", "recorded"):
            s = pooled(runs[mode])
            cells += [f"{s['autonomy_pct']:.1f}% ({s['elapsed_s']:.0f} s, {s['mean_speed_mph']:.0f} mph)",
                      str(s["interventions"]), str(s["interventions_path"]), f"{s['mean_abs_centre_offset_m']:.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
        if a.json:
            a.json.write_text(json.dumps(every, indent=1))


if __name__ == "__main__":
    main()
