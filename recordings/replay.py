"""bidil-replay: the mock simulator. Replays a recorded drive through a drive server, headless.

It speaks the simulator's exact bytes (recordings.sim_client), sends the recorded frames in
order with the recorded speed and steering (in degrees, as the simulator reports it), waits
for each reply in lock-step, and compares the predicted steering with the recorded one.

With --closed-loop the recording becomes a world the model drives (recordings.worlds.recorded.world):
the car drives along the recorded path at the speed the server's throttle gives it (or the
recorded speed), each frame is warped to where it is, and the report is the autonomy with the
road-relative and path-relative interventions, the offsets along the drive and a strip of
synthesised frames. --expert drives it with the recorded path's expert instead
(recordings/expert.py), no server: what the world charges a car that follows
the human's line.

Time: a server that --model starts is told the simulated frame period (bidil-drive --fixed-dt
1/fps; fps: --fps, default the recording's median rate), in plain replay too, so a stateful model
sees the dt it would see in the simulator. A server you start yourself for --url should get the
same --fixed-dt, or use --realtime.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import re
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from models.defaults import BACKENDS, DEFAULT_MODEL
from models.perturb import parse_perturbation
from models.threads import add_threads_argument
from recordings.logs.camera import RENDERER_CAMERA, UDACITY_CAMERA
from recordings.logs.driving_log import DrivingLogError, read_driving_log
from recordings.logs.path import frame_rate, row_times
from recordings.sim_client import ProtocolError, SimulatorClient
from recordings.worlds.recorded.road import CENTRE_ESTIMATES, ROADS
from recordings.worlds.recorded.world import FPS_RANGE
from server import protocol



class ReplayInputError(ValueError):
    """The log, model or report folder cannot be used (exit code 2)."""


@dataclass
class ServerProcess:
    """A running `bidil-drive` child process: its ws:// URL, port, and the log lines so far."""

    proc: subprocess.Popen
    port: int
    lines: list[str]

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"


@contextmanager
def drive_server(args: list[str], timeout_s: float = 60.0, command: list[str] | None = None):
    """Start `bidil-drive ARGS` on a free port (loopback unless ARGS name --host) and wait for
    its start line; yields a ServerProcess whose `lines` keep collecting its log. `command`
    replaces bidil-drive with another server that takes --port/--host and logs the same line.

    A child process, not a thread: a server sharing the client's interpreter (and GIL) doubles the
    round trip, and this way the figures are those a user sees against the real simulator.
    """
    exe = Path(sys.executable).parent / "bidil-drive"
    cmd = command or ([str(exe)] if exe.exists() else [sys.executable, "-m", "server"])
    host = [] if "--host" in args else ["--host", "127.0.0.1"]
    proc = subprocess.Popen([*cmd, *args, "--port", "0", *host], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + timeout_s
        port = None
        for line in proc.stderr:
            lines.append(line.rstrip("\n"))
            m = re.search(r"serving .* on http://[^ ]+:(\d+),", line)
            if m:
                port = int(m.group(1))
                break
            if time.monotonic() > deadline:
                break
        if port is None:
            last = next((l for l in reversed(lines) if l.strip()), "no output")
            raise ReplayInputError(f"bidil-drive did not start: {last}")
        threading.Thread(target=lambda: [lines.append(x.rstrip("\n")) for x in proc.stderr], daemon=True).start()
        yield ServerProcess(proc, port, lines)
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def add_server_arguments(p: argparse.ArgumentParser) -> None:
    """The options passed on to the bidil-drive that --model starts."""
    add_threads_argument(p)
    p.add_argument("--backend", choices=BACKENDS,
                   help="passed to bidil-drive (--model); default: bidil-drive's")


def server_options(a: argparse.Namespace) -> list[str]:
    return [*(["--threads", str(a.threads)] if a.threads else []), *(["--backend", a.backend] if a.backend else [])]


def replay(log_dir: Path, url: str, frames: int | None = None, timeout_s: float = 10.0,
           progress: bool = True, realtime: bool = False) -> tuple[list[dict], dict]:
    """Replay a recording through the server at `url`. Returns (per-frame rows, summary).

    realtime: send each frame no earlier than its recorded time after the first (recording
    pauses are cut to 1 s); otherwise as fast as the server answers.

    Raises ProtocolError on any protocol breach (no reply in time, malformed or missing reply).
    """
    log = read_driving_log(log_dir)
    todo = log.frames[:frames] if frames else log.frames
    if not todo:
        raise ReplayInputError(f"{log_dir}: no usable frames")
    from tqdm import tqdm

    rows = []
    start = time.perf_counter()
    with SimulatorClient(url, timeout_s=timeout_s) as client:
        kind, _ = client.recv_reply()  # the steer a drive server sends on connect
        bar = tqdm(todo, desc=f"replay {log_dir.name}", unit="frame", disable=not progress, file=sys.stderr)
        due, previous = time.monotonic(), None
        for f in bar:
            if realtime and previous is not None and f.timestamp_s is not None and previous.timestamp_s is not None:
                due += min(max(f.timestamp_s - previous.timestamp_s, 0.0), 1.0)
                time.sleep(max(0.0, due - time.monotonic()))
            previous = f
            jpeg = f.center.read_bytes()
            t = time.perf_counter()
            client.send_telemetry(f.steering * protocol.STEERING_LIMIT_DEG, f.throttle, f.speed_mph, jpeg)
            kind, payload = client.recv_reply()
            rtt_ms = (time.perf_counter() - t) * 1e3
            if kind != "steer":
                raise ProtocolError(f"frame {f.center.name}: expected steer, got {kind}")
            try:
                steering, _ = protocol.parse_number(payload["steering_angle"])
                throttle, _ = protocol.parse_number(payload["throttle"])
            except protocol.TelemetryError as e:
                raise ProtocolError(f"frame {f.center.name}: unparsable steer {payload}: {e}") from None
            rows.append({"frame": len(rows), "image": f.center.name, "time_s": f.timestamp_s,
                         "recorded_steering": f.steering, "predicted_steering": steering,
                         "throttle": throttle, "speed_mph": f.speed_mph, "round_trip_ms": rtt_ms})
            bar.set_postfix(rtt=f"{rtt_ms:.1f}ms", refresh=False)
        bar.close()
    wall = time.perf_counter() - start
    return rows, summarize(rows, wall, log_dir, url, len(log.missing))


def recorded_world(log_dir: Path, frames: int | None = None, val_frac: float | None = None, **kw):
    """The RecordedWorld of `log_dir` (kw: RecordedWorld's speed_mode, fps, road, geometry);
    unusable input is a ReplayInputError."""
    from recordings.worlds.recorded.world import RecordedWorld

    try:
        return RecordedWorld.from_dir(log_dir, frames=frames, val_frac=val_frac, **kw)
    except ValueError as e:
        raise ReplayInputError(str(e)) from None


def closed_loop_replay(world, url: str, timeout_s: float = 10.0, progress: bool = True, realtime: bool = False):
    """Drive `world` (a RecordedWorld) closed loop through the server at `url`; returns it, with
    its rows, and the frames per second driven. Raises ProtocolError on any protocol breach."""
    from tqdm import tqdm

    from recordings.driver import drive, server_control

    start = time.perf_counter()
    with SimulatorClient(url, timeout_s=timeout_s) as client:
        client.recv_reply()  # the steer a drive server sends on connect
        control = server_control(client, strict=True)
        with tqdm(desc=f"closed loop {Path(world.log.root).name}", unit="frame", disable=not progress,
                  file=sys.stderr) as bar:
            drive(world, control, realtime, bar)
    return world, len(world.rows) / max(time.perf_counter() - start, 1e-9)


def write_closed_loop_report(report_dir: Path, world, url: str, frames_per_s: float) -> dict:
    """report.csv (per frame), summary.json, offset.png and frames.png in `report_dir`."""
    from dataclasses import asdict

    from recordings.worlds.recorded.world import frame_strip, plot_offsets

    summary = {**world.summary(), "url": url, "protocol_errors": 0, "frames_per_s": round(frames_per_s, 1),
               "report": str(report_dir)}
    write_rows_and_summary(report_dir, [asdict(r) for r in world.rows], summary)
    plot_offsets(world, report_dir / "offset.png")
    frame_strip(world, report_dir / "frames.png")
    return summary


def summarize(rows: list[dict], wall_s: float, log_dir: Path, url: str, missing: int) -> dict:
    err = np.array([r["predicted_steering"] - r["recorded_steering"] for r in rows])
    rtt = np.array([r["round_trip_ms"] for r in rows])
    return {
        "log": str(log_dir), "url": url, "frames": len(rows), "rows_missing_images": missing,
        "protocol_errors": 0, "frames_per_s": round(len(rows) / wall_s, 2),
        "round_trip_ms_p50": round(float(np.percentile(rtt, 50)), 3),
        "round_trip_ms_p99": round(float(np.percentile(rtt, 99)), 3),
        "steering_mse": float(np.mean(err ** 2)), "steering_mae": float(np.mean(np.abs(err))),
    }


def write_report(report_dir: Path, rows: list[dict], summary: dict) -> list[Path]:
    """report.csv (per frame), summary.json and steering.png in `report_dir`."""
    csv_path = write_rows_and_summary(report_dir, rows, summary)
    png = report_dir / "steering.png"
    plot_steering(rows, summary, png)
    return [csv_path, report_dir / "summary.json", png]


def write_rows_and_summary(report_dir: Path, rows: list[dict], summary: dict) -> Path:
    """report.csv (one row per frame) and summary.json in `report_dir`; returns the CSV's path."""
    report_dir.mkdir(parents=True, exist_ok=True)
    csv_path = report_dir / "report.csv"
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (report_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return csv_path


def plot_steering(rows: list[dict], summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r["frame"] for r in rows]  # frames, not seconds: recordings pause, and gaps would hide that
    fig, ax = plt.subplots(figsize=(10, 3.6), dpi=100)
    ax.plot(x, [r["recorded_steering"] for r in rows], label="recorded", color="#444", lw=1.2)
    ax.plot(x, [r["predicted_steering"] for r in rows], label="predicted", color="#d9480f", lw=1.2)
    ax.set_xlabel("frame")
    ax.set_ylabel("steering (normalised)")
    ax.set_ylim(-1.05, 1.05)
    ax.set_title(f"{Path(summary['log']).name}: MSE {summary['steering_mse']:.4f}, "
                 f"MAE {summary['steering_mae']:.3f}, {summary['frames']} frames")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def speed_option(p: argparse.ArgumentParser, value: str) -> float | None:
    """--speed server|recorded|MPH -> the set speed to give bidil-drive (None: its default)."""
    if value in ("server", "recorded"):
        return None
    try:
        mph = float(value)
    except ValueError:
        p.error(f"--speed must be server, recorded or a set speed in mph, got {value!r}")
    if not 0 < mph <= 30:
        p.error("--speed in mph must be in (0, 30]")
    return mph


def default_report_dir(log_dir: Path) -> Path:
    return Path.cwd() / f"replay_{log_dir.resolve().name}_{datetime.now():%Y%m%d-%H%M%S}"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="bidil-replay", description="Replay a recorded drive through a drive server.")
    p.add_argument("log_dir", type=Path, help="a recording: driving_log.csv + IMG/")
    p.add_argument("--url", default="ws://127.0.0.1:4567", help="the drive server (default ws://127.0.0.1:4567)")
    p.add_argument("--model", type=Path, nargs="?", const=DEFAULT_MODEL,
                   help="start bidil-drive with this model on a free port first (alone: the shipped default)")
    p.add_argument("--frames", type=int, help="replay only the first N frames")
    p.add_argument("--report", type=Path, metavar="DIR",
                   help="folder for report.csv, summary.json, steering.png (default ./replay_<log>_<time>)")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for each reply (default 10)")
    p.add_argument("--realtime", action="store_true", help="pace frames at their recorded times")
    p.add_argument("--closed-loop", action="store_true",
                   help="drive the recording closed loop: frames warped to where the model's steering and the "
                        "server's throttle put the car; reports autonomy and interventions (report.csv, summary.json, "
                        "offset.png, frames.png)")
    p.add_argument("--speed", default="server", metavar="server|recorded|MPH",
                   help="with --closed-loop: the car's speed follows the server's throttle (server, the default: "
                        "bidil-drive's set speed; MPH: that set speed for the bidil-drive --model starts) or is "
                        "the recorded speed (recorded, NVIDIA's convention)")
    p.add_argument("--fps", type=float, help="simulated frames per second, 10 to 60 (default: the recording's rate)")
    p.add_argument("--track", choices=sorted(ROADS), default="lake",
                   help="with --closed-loop: the Udacity track recorded, for its road's half-width (default lake)")
    p.add_argument("--camera", choices=("udacity", "renderer"), default="udacity",
                   help="with --closed-loop: the camera geometry, the Udacity simulator's calibrated one or bidil-sim's "
                        "renderer (for its recordings)")
    p.add_argument("--half-width", type=float, metavar="M",
                   help="with --closed-loop: the road's half-width in m (default: the --track's measured one)")
    p.add_argument("--centre", choices=CENTRE_ESTIMATES,
                   help="with --closed-loop: the road's centre line from the recorded path's low-pass (path, the "
                        "lake's), measured in the images from the road's edges (images: exact on clean roads, "
                        "unreliable on the real jungle track) or from its painted centre line (paint, the jungle's) "
                        "(default: the --track's own)")
    p.add_argument("--gaps", type=int, nargs=2, metavar=("LO", "HI"),
                   help="with --closed-loop: irregular frames, each a random LO to HI frame periods after the last "
                        "(a slow or stalling simulator); the telemetry then carries the simulated clock, and the "
                        "bidil-drive that --model starts reads it (--sim-clock)")
    p.add_argument("--perturb", metavar="KIND:X",
                   help="with --closed-loop: camera noise on every frame sent, as bidil-eval --perturb "
                        "(gaussian:VAR, brightness:DELTA, blur:SIGMA, gamma:G, jpeg:QUALITY)")
    p.add_argument("--seed", type=int, default=0, help="with --gaps or --perturb: their random seed (default 0)")
    p.add_argument("--expert", action="store_true",
                   help="with --closed-loop: drive with the recorded path's expert instead of a model (its pose "
                        "known, no camera, no server; the human's own steering): the world's ceiling")
    p.add_argument("--expert-smooth-s", type=float, default=0.0, metavar="S",
                   help="with --expert: the human's steering smoothed over S s (default 0; 1.5: DAgger's labeller, "
                        "what a model that learned its labels scores)")
    p.add_argument("--part", choices=("all", "val"), default="all",
                   help="with --closed-loop, val: only the held-out last --val-frac of the log, as bidil-train splits it")
    p.add_argument("--val-frac", type=float, default=0.2)
    add_server_arguments(p)
    a = p.parse_args(argv)
    if a.part == "val" and not a.closed_loop:
        p.error("--part val goes with --closed-loop")
    if (a.gaps or a.perturb) and not a.closed_loop:
        p.error("--gaps and --perturb go with --closed-loop")
    if a.expert and (not a.closed_loop or a.model is not None or a.realtime):
        p.error("--expert goes with --closed-loop, without --model or --realtime (it needs no server)")
    if a.expert_smooth_s != 0.0 and not a.expert or a.expert_smooth_s < 0:
        p.error("--expert-smooth-s takes S >= 0 and goes with --expert")
    if a.gaps and a.realtime:
        p.error("--gaps is simulated time; it does not go with --realtime")
    try:
        perturbation = parse_perturbation(a.perturb) if a.perturb else None
    except ValueError as e:
        p.error(str(e))
    set_speed = speed_option(p, a.speed)
    if a.fps is not None and not FPS_RANGE[0] <= a.fps <= FPS_RANGE[1]:
        p.error(f"--fps must be between {FPS_RANGE[0]:g} and {FPS_RANGE[1]:g}")
    report_dir = a.report or default_report_dir(a.log_dir)
    try:
        if report_dir.exists() and any(report_dir.iterdir()):
            raise ReplayInputError(f"{report_dir} is not empty; choose another --report folder")
        if a.frames is not None and a.frames < 1:
            raise ReplayInputError("--frames must be >= 1")
        log = read_driving_log(a.log_dir)  # unusable input is exit 2 before any connection
        if a.closed_loop:
            road = ROADS[a.track] if a.half_width is None else dataclasses.replace(ROADS[a.track], half_width_m=a.half_width,
                                                                                     note="--half-width")
            road = road if a.centre is None else dataclasses.replace(road, centre=a.centre)
            geometry = RENDERER_CAMERA if a.camera == "renderer" else UDACITY_CAMERA
            world = recorded_world(a.log_dir, a.frames, a.val_frac if a.part == "val" else None, road=road, geometry=geometry,
                                   speed_mode="recorded" if a.speed == "recorded" else "server", fps=a.fps,
                                   gaps=tuple(a.gaps) if a.gaps else None, perturbation=perturbation, seed=a.seed)
            fps = world.fps
            run = lambda url: closed_loop_replay(world, url, a.timeout, realtime=a.realtime)  # noqa: E731
        else:
            fps = a.fps or float(np.clip(frame_rate(row_times(log.frames)), *FPS_RANGE))
            run = lambda url: replay(a.log_dir, url, a.frames, a.timeout, realtime=a.realtime)  # noqa: E731
        if a.expert:
            from recordings.expert import expert_drive

            start = time.perf_counter()
            world = expert_drive(world, set_speed, smooth_s=a.expert_smooth_s)
            result = world, len(world.rows) / max(time.perf_counter() - start, 1e-9)
        elif a.model is not None:
            if not a.model.exists():
                raise ReplayInputError(f"{a.model}: no such model file")
            clock = [] if a.realtime else ["--sim-clock"] if a.gaps else ["--fixed-dt", f"{1 / fps:.6f}"]  # simulated time
            speed = [] if set_speed is None else ["--speed", f"{set_speed:g}"]
            with drive_server([str(a.model), *clock, *speed, *server_options(a)]) as server:
                print("bidil-drive:", next(line for line in server.lines if "serving" in line).split(": ", 1)[-1],
                      file=sys.stderr)
                result = run(server.url)
        else:
            result = run(a.url)
    except (ReplayInputError, DrivingLogError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2)
    except ProtocolError as e:
        print(f"protocol error: {e}", file=sys.stderr)
        print(json.dumps({"log": str(a.log_dir), "protocol_errors": 1, "error": str(e)}))
        raise SystemExit(1)
    if a.closed_loop:
        driver = "expert" if a.expert else a.url if a.model is None else "bidil-drive --model"
        summary = write_closed_loop_report(report_dir, result[0], driver, result[1])
        print(f"closed loop: frames {summary['frames']} ({summary['frames_per_s']:.0f}/s) | {summary['speed_mode']} "
              f"speed, mean {summary['mean_speed_mph']:.1f} mph, {summary['fps']:g} fps | autonomy "
              f"{summary['autonomy_pct']:.1f}% | {summary['interventions']} interventions (road), "
              f"{summary['interventions_path']} at 1 m from the path | mean |offset from the centre line| "
              f"{summary['mean_abs_centre_offset_m']:.2f} m | report {report_dir}", file=sys.stderr)
        print(json.dumps(summary))
        return
    rows, summary = result
    summary["report"] = str(report_dir)
    write_report(report_dir, rows, summary)
    print(f"frames {summary['frames']} | {summary['frames_per_s']:.1f} frames/s | round trip p50 "
          f"{summary['round_trip_ms_p50']:.2f} ms p99 {summary['round_trip_ms_p99']:.2f} ms | steering MSE "
          f"{summary['steering_mse']:.4f} MAE {summary['steering_mae']:.4f} | report {report_dir}", file=sys.stderr)
    print(json.dumps(summary))
