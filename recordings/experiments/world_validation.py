"""Does the recorded world agree with the truth? Checked where the truth is known: bidil-sim.

    python -m recordings.experiments.world_validation --work world-validation [--tracks lake jungle desert]

1. bidil-sim's pure-pursuit expert records one lap of each track by day (12 mph, drifting off
   the centre line and back, three cameras, simulated time).
2. Each log becomes a recorded world from the log alone: the renderer's camera geometry is the
   calibration; the road's half-width is measured from the log's images
   (recordings.worlds.recorded.road.measure_half_width) and the centre line estimated from the
   recorded path. Nothing of bidil-sim's track (centre line, width) is read.
3. A panel of models drives both worlds through one bidil-drive each, at the same set speed (the
   server's default, 9 mph) and frame period (1/15 s): in bidil-sim one lap, in the recorded
   world the expert's lap.
4. The table puts bidil-sim's laps, time off the road and mean |cross-track error| beside the
   recorded world's autonomy, interventions and mean |offset from its estimated centre line|,
   and checks: every model that stays on bidil-sim's road scores >= 95% in the recorded world of
   that track; every model that leaves it is charged at least one intervention there; the
   Spearman rank correlation of bidil-sim's ranking (distance driven, then mean |cross-track
   error|) with the recorded world's autonomy is >= 0.8 on each track.

The panel: the shipped seven, three of the authors' checkpoints (../shared/paper; skipped where
absent), a policy that never steers and one that steers the wrong way (the shipped cnn with its
output layer zeroed, and negated). Results go to WORK/results.json, with the commit, date, machine
and command (models/results.py); the table is printed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from models.defaults import DEFAULT_MODEL
from recordings.worlds.synthetic.world import FRAME_HZ  # bidil-sim's frame rate

PRETRAINED = DEFAULT_MODEL.parent
SHIPPED = ("cnn", "cnn_ncp", "cnn_dncp", "cnn_dncp_v2", "cnn_dncp_v3", "cnn_dncp_v4", "sim_cnn_dncp_v2")
AUTHORS = ("cnn", "cnn_ncp", "cnn_dncp_v2")
SHARED = Path(__file__).resolve().parents[3] / "shared"
EXPERT_SPEED_MPH = 12.0
SET_SPEED_MPH = 9.0
MIN_AUTONOMY = 95.0
MIN_SPEARMAN = 0.8


def record_expert(track: str, out: Path, laps: float = 1.0, seed: int = 0) -> Path:
    """One expert drive of `track` by day as a Udacity recording in `out` (reused if there)."""
    from datetime import datetime

    from recordings.logs.driving_log import DrivingLogWriter
    from recordings.worlds.synthetic.track import TRACKS
    from recordings.worlds.synthetic.world import drive_track, expert_control

    if (out / "driving_log.csv").is_file():
        return out
    writer = DrivingLogWriter(out)
    try:
        drive_track(TRACKS[track], "day", laps, expert_control(TRACKS[track], EXPERT_SPEED_MPH, seed), recorder=writer,
                    seed=seed, clock_start=datetime(2026, 1, 1, 12))
    finally:
        writer.close()
    return out


def control_models(work: Path) -> dict[str, Path]:
    """never_steer and wrong_way: the shipped cnn with its output layer zeroed, and negated."""
    import torch

    from models.checkpoint import load_model, save_model

    out = {}
    for name, scale in (("never_steer", 0.0), ("wrong_way", -1.0)):
        path = work / "models" / f"{name}.pt"
        if not path.exists():
            net, rec = load_model(PRETRAINED / "cnn.pt")
            with torch.no_grad():
                net.head[-1].weight.mul_(scale)
                net.head[-1].bias.mul_(scale)
            save_model(path, net, preprocess=rec["preprocess"], time_unit=rec["time_unit"],
                       nominal_dt_s=rec["nominal_dt_s"], provenance={"source": f"shipped cnn, output x {scale:g}"})
        out[name] = path
    return out


def authors_models(work: Path, archs=AUTHORS) -> dict[str, Path]:
    """The authors' checkpoints of `archs`, imported once into WORK/models (none where absent)."""
    from models.checkpoint import save_model
    from models.keras_import import import_keras

    out = {}
    for arch in archs:
        h5 = sorted((SHARED / "paper" / "checkpoints" / "udacity").glob(f"{arch}_model-*.h5"))
        if not h5:
            continue
        pt = work / "models" / f"authors_{arch}.pt"
        if not pt.exists():
            net, provenance = import_keras(h5[0])
            save_model(pt, net, time_unit="frame", provenance=provenance)
        out[f"authors_{arch}"] = pt
    return out


def drive_both(model: Path, worlds: dict[str, tuple[Path, float]], laps: float = 1.0) -> dict[str, dict]:
    """Drive `model` through one bidil-drive in bidil-sim (`laps` laps) and in the recorded world
    of each track (worlds: track -> (expert log, measured half-width)). Returns track -> results."""
    from recordings.driver import drive, server_control
    from recordings.replay import drive_server
    from recordings.sim_client import SimulatorClient
    from recordings.logs.camera import RENDERER_CAMERA
    from recordings.worlds.recorded.road import Road
    from recordings.worlds.recorded.world import RecordedWorld
    from recordings.worlds.synthetic.track import TRACKS
    from recordings.worlds.synthetic.world import drive_track

    out = {}
    args = [str(model), "--speed", f"{SET_SPEED_MPH:g}", "--fixed-dt", f"{1 / FRAME_HZ:.6f}", "--threads", "1"]
    with drive_server(args) as server:
        for track, (log, half_width) in worlds.items():
            with SimulatorClient(server.url) as client:
                client.recv_reply()
                sim = drive_track(TRACKS[track], "day", laps, server_control(client), max_sim_s=400.0).summary()
            world = RecordedWorld.from_dir(log, geometry=RENDERER_CAMERA, road=Road(half_width), fps=FRAME_HZ)
            with SimulatorClient(server.url) as client:
                client.recv_reply()
                drive(world, server_control(client, strict=True))
            out[track] = {"sim": sim, "recorded": world.summary()}
    return out


def ranks(values: list[tuple]) -> np.ndarray:
    """1-based ranks of `values` (tuples compared in order, higher better), ties averaged."""
    order = sorted(range(len(values)), key=lambda i: values[i], reverse=True)
    r = np.zeros(len(values))
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        r[order[i:j + 1]] = (i + j) / 2 + 1
        i = j + 1
    return r


def spearman(a: list[tuple], b: list[tuple]) -> float:
    """Spearman's rank correlation of two scorings of the same items (higher better)."""
    ra, rb = ranks(a), ranks(b)
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def sim_score(sim: dict) -> tuple:
    """bidil-sim's ranking: distance driven, then mean |cross-track error| (less is better)."""
    return (round(sim["distance_laps"], 2), -round(sim["mean_cross_track_m"], 2))


def stayed_on_road(sim: dict, laps: float = 1.0) -> bool:
    return sim["time_off_road_s"] == 0.0 and sim["distance_laps"] >= laps - 1e-3


def check(results: dict[str, dict[str, dict]], laps: float = 1.0) -> dict[str, dict]:
    """Per track: the requirements of the module's docstring, with what failed."""
    out = {}
    tracks = sorted({t for r in results.values() for t in r})
    for track in tracks:
        names = [n for n in results if track in results[n]]
        rows = [results[n][track] for n in names]
        bad_on = [n for n, r in zip(names, rows) if stayed_on_road(r["sim"], laps) and r["recorded"]["autonomy_pct"] < MIN_AUTONOMY]
        bad_off = [n for n, r in zip(names, rows) if not stayed_on_road(r["sim"], laps) and r["recorded"]["interventions"] < 1]
        rho = spearman([sim_score(r["sim"]) for r in rows], [(r["recorded"]["autonomy_pct"],) for r in rows])
        out[track] = {"stayed_on_but_below_95": bad_on, "left_but_not_charged": bad_off, "spearman": round(rho, 3),
                      "passed": not bad_on and not bad_off and rho >= MIN_SPEARMAN}
    return out


def table(results: dict[str, dict[str, dict]], widths: dict[str, float]) -> str:
    lines = ["| track | model | bidil-sim: laps | off road s | mean abs xte m | recorded world: autonomy | "
             "interventions | at 1 m from the path | mean abs offset from its centre line m |",
             "|---|---|---|---|---|---|---|---|---|"]
    for track in widths:
        for name, r in results.items():
            if track not in r:
                continue
            s, w = r[track]["sim"], r[track]["recorded"]
            lines.append(f"| {track} | {name} | {s['distance_laps']:.2f} | {s['time_off_road_s']:.1f} | "
                         f"{s['mean_cross_track_m']:.2f} | {w['autonomy_pct']:.1f}% | {w['interventions']} | "
                         f"{w['interventions_path']} | {w['mean_abs_centre_offset_m']:.2f} |")
    return "\n".join(lines)


def run(work: Path, tracks: list[str], models: dict[str, Path], laps: float = 1.0, progress: bool = True,
        started: dict | None = None) -> dict:
    """Record `laps` expert laps per track, measure, drive the panel as far; returns {"widths",
    "results", "checks"} (also WORK/results.json, which a rerun continues from, with `started`:
    models.results.stamp() of the command)."""
    from tqdm import tqdm

    from recordings.logs.camera import RENDERER_CAMERA
    from recordings.worlds.recorded.road import measure_half_width

    work.mkdir(parents=True, exist_ok=True)
    logs = {t: record_expert(t, work / f"expert-{t}", laps) for t in tracks}
    widths = {t: round(measure_half_width([logs[t]], RENDERER_CAMERA), 2) for t in tracks}
    saved = work / "results.json"
    results = json.loads(saved.read_text())["results"] if saved.exists() else {}
    for name, model in tqdm(models.items(), desc="panel", unit="model", disable=not progress, file=sys.stderr):
        if all(t in results.get(name, {}) for t in tracks):
            continue
        results[name] = {**results.get(name, {}), **drive_both(model, {t: (logs[t], widths[t]) for t in tracks}, laps)}
        saved.write_text(json.dumps({"widths": widths, "results": results}, indent=1))
    results = {n: {t: r[t] for t in tracks if t in r} for n, r in results.items() if n in models}
    out = {"widths": widths, "results": results, "checks": check(results, laps)}
    saved.write_text(json.dumps({**(started or {}), **out}, indent=1))
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m recordings.experiments.world_validation",
                                description=__doc__.splitlines()[0])
    p.add_argument("--work", type=Path, default=Path("world-validation"))
    p.add_argument("--tracks", nargs="+", default=["lake", "jungle", "desert"])
    p.add_argument("--models", nargs="+", help="names to drive (default: the whole panel)")
    a = p.parse_args(argv)
    panel = {n: PRETRAINED / f"{n}.pt" for n in SHIPPED}
    panel.update(authors_models(a.work))
    panel.update(control_models(a.work))
    if a.models:
        unknown = set(a.models) - set(panel)
        if unknown:
            p.error(f"unknown models {sorted(unknown)}; the panel: {sorted(panel)}")
        panel = {n: panel[n] for n in a.models}
    from models.results import stamp

    out = run(a.work, a.tracks, panel, started=stamp(argv))
    print(table(out["results"], out["widths"]))
    print("\nmeasured road half-widths (m): " + ", ".join(f"{t} {w}" for t, w in out["widths"].items()))
    for track, c in out["checks"].items():
        print(f"{track}: {'PASS' if c['passed'] else 'FAIL'} (Spearman {c['spearman']}; stayed on the road but "
              f"below 95%: {c['stayed_on_but_below_95'] or 'none'}; left it but not charged: "
              f"{c['left_but_not_charged'] or 'none'})")


if __name__ == "__main__":
    main()
