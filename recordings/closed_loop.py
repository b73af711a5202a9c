"""bidil-sim: a headless closed-loop simulator that drives a drive server with the simulator's
exact bytes, so driving quality is measured without the Unity simulator.

    bidil-sim --track lake --weather day [--url ws://127.0.0.1:4567 | --model [MODEL.pt]] [--laps 1]
    bidil-sim --track lake --expert --record DIR      # an expert (pure pursuit) records a Udacity log

Each frame: render the centre camera at the car's pose, send it as telemetry (the car's steering
in degrees, throttle, speed in mph), apply the server's steering and throttle to a kinematic
bicycle model for one frame period (1/15 s of simulated time, fixed physics steps). Measured:
laps completed, time off the road, mean and max cross-track error, mean speed. Writes a JSON
report and a PNG of the driven path over the track map.

Simulated time runs lock-step with the server's answers, faster than real time, unless
--realtime paces it. With --model the server is told the simulated frame period (--fixed-dt);
a server you start yourself for --url should get `--fixed-dt 0.0667` too, or --realtime here,
so that models trained in seconds see the time that passed in the simulation.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path

import cv2
import numpy as np

from recordings.car import MPH, STEER_LIMIT_DEG, WHEELBASE_M, Car
from recordings.render import WEATHERS, render
from recordings.track import TRACKS, Track

FRAME_HZ = 15.0


def encode_jpeg(rgb: np.ndarray) -> bytes:
    """JPEG at quality 75, the default of the Unity encoder the simulator uses."""
    return cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 75])[1].tobytes()


def pure_pursuit(track: Track, car: Car, index: int, lookahead_m: float = 8.0, offset_m: float = 0.0) -> float:
    """The expert's normalised steering towards the centre line (shifted `offset_m` to the left)."""
    j = (index + int(lookahead_m / 0.5)) % len(track.centre)
    h = float(track.heading(j))
    tx = track.centre[j, 0] - offset_m * math.sin(h)
    ty = track.centre[j, 1] + offset_m * math.cos(h)
    dx, dy = tx - car.x, ty - car.y
    lat = -dx * math.sin(car.yaw) + dy * math.cos(car.yaw)  # + left
    dist2 = max(dx * dx + dy * dy, 1e-6)
    delta = math.atan(2.0 * lat * WHEELBASE_M / dist2)
    return max(-1.0, min(1.0, -math.degrees(delta) / STEER_LIMIT_DEG))


@dataclass
class DriveReport:
    track: str
    weather: str
    frames: int = 0
    laps: float = 0.0
    sim_time_s: float = 0.0
    off_road_s: float = 0.0
    cross_track: list[float] = field(default_factory=list)
    speeds: list[float] = field(default_factory=list)
    path: list[tuple[float, float]] = field(default_factory=list)

    def summary(self) -> dict:
        xte = np.abs(self.cross_track) if self.cross_track else np.zeros(1)
        return {"track": self.track, "weather": self.weather, "frames": self.frames,
                "laps_completed": int(self.laps + 1e-9), "distance_laps": round(self.laps, 3),
                "sim_time_s": round(self.sim_time_s, 2), "time_off_road_s": round(self.off_road_s, 2),
                "mean_cross_track_m": round(float(xte.mean()), 3), "max_cross_track_m": round(float(xte.max()), 3),
                "mean_speed_mph": round(float(np.mean(self.speeds)) if self.speeds else 0.0, 2)}


def drive(track: Track, weather: str, laps: float, control, max_sim_s: float = 600.0, realtime: bool = False,
          recorder=None, seed: int = 0, start_speed_mph: float = 0.0, clock_start: datetime | None = None) -> DriveReport:
    """Drive `laps` laps from the start line. control(frame_jpeg, car, index) -> (steering, throttle).

    recorder: a DrivingLogWriter for the three cameras; its rows are stamped with simulated time
    from `clock_start` when given (deterministic logs), else with the wall clock.
    """
    rng = np.random.default_rng(seed)
    i0 = 0
    h0 = float(track.heading(i0))
    car = Car(*track.centre[i0], h0, start_speed_mph * MPH)
    rep = DriveReport(track.name, weather)
    index, travelled, last_s = i0, 0.0, 0.0
    off_streak = 0.0
    t_wall = time.monotonic()
    while travelled < laps * track.length_m and rep.sim_time_s < max_sim_s:
        index, s, lateral = track.frame_of(car.x, car.y, index)
        delta_s = (s - last_s + track.length_m / 2) % track.length_m - track.length_m / 2
        travelled += delta_s if rep.frames else 0.0
        last_s = s
        frame = render(track, car.x, car.y, car.yaw, weather, index_hint=index, rng=rng)
        jpeg = encode_jpeg(frame)
        steering, throttle = control(jpeg, car, index)
        if recorder is not None:
            sides = [encode_jpeg(render(track, car.x, car.y, car.yaw, weather, cam, index, rng)) for cam in ("left", "right")]
            when = None if clock_start is None else clock_start + timedelta(seconds=rep.frames / FRAME_HZ)
            recorder.write(jpeg, steering, max(0.0, throttle), car.speed_mph,
                           brake=max(0.0, -throttle), when=when, left=sides[0], right=sides[1])
        car.step(steering, throttle, 1.0 / FRAME_HZ)
        rep.frames += 1
        rep.sim_time_s += 1.0 / FRAME_HZ
        rep.cross_track.append(lateral)
        rep.speeds.append(car.speed_mph)
        rep.path.append((car.x, car.y))
        if abs(lateral) > track.half_width_m:
            rep.off_road_s += 1.0 / FRAME_HZ
            off_streak += 1.0 / FRAME_HZ
            if off_streak > 5.0 or abs(lateral) > 4 * track.half_width_m:
                break  # left the road for good
        else:
            off_streak = 0.0
        if realtime:
            time.sleep(max(0.0, t_wall + rep.sim_time_s - time.monotonic()))
    rep.laps = travelled / track.length_m
    return rep


def expert_control(track: Track, set_speed_mph: float = 12.0, seed: int = 0):
    """Pure pursuit with recovery manoeuvres: every few seconds the target line moves up to 2.5 m
    to one side for a moment, so the log holds drifts away from the centre and the way back."""
    rng = np.random.default_rng(seed)
    state = {"offset": 0.0, "until": 0, "frame": 0}

    def control(jpeg, car, index):
        state["frame"] += 1
        if state["frame"] >= state["until"]:
            drifting = state["offset"] == 0.0 and rng.random() < 0.5
            state["offset"] = float(rng.uniform(-2.5, 2.5)) if drifting else 0.0
            state["until"] = state["frame"] + int(rng.integers(15, 45))
        steering = pure_pursuit(track, car, index, offset_m=state["offset"])
        throttle = max(-1.0, min(1.0, 0.3 * (set_speed_mph - car.speed_mph)))
        return steering, throttle

    return control


def server_control(client):
    from server import protocol

    def control(jpeg, car, index):
        client.send_telemetry(car.steering_deg, 0.0, car.speed_mph, jpeg)
        kind, payload = client.recv_reply()
        if kind != "steer":
            return 0.0, 0.0
        return (protocol.parse_number(payload["steering_angle"])[0], protocol.parse_number(payload["throttle"])[0])

    return control


def plot_path(track: Track, rep: DriveReport, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = np.vstack([track.centre, track.centre[:1]])
    h = track.heading(np.arange(len(c)) % len(track.centre))
    n = np.stack([-np.sin(h), np.cos(h)], axis=1) * track.half_width_m
    fig, ax = plt.subplots(figsize=(6, 6), dpi=100)
    ax.fill(*np.vstack([c + n, (c - n)[::-1]]).T, color="#ccc", lw=0)
    ax.plot(*(c + n).T, color="#666", lw=0.8)
    ax.plot(*(c - n).T, color="#666", lw=0.8)
    p = np.array(rep.path) if rep.path else np.zeros((1, 2))
    off = np.abs(rep.cross_track) > track.half_width_m if rep.cross_track else np.zeros(1, bool)
    ax.plot(p[:, 0], p[:, 1], color="#1971c2", lw=1.4, label="driven path")
    if off.any():
        ax.scatter(p[off, 0], p[off, 1], s=6, color="#e03131", label="off the road", zorder=3)
    ax.plot(*track.centre[0], "k^", ms=8, label="start")
    s = rep.summary()
    ax.set_title(f"{track.name}, {rep.weather}: {s['distance_laps']:.2f} laps, off road {s['time_off_road_s']} s,\n"
                 f"mean |xte| {s['mean_cross_track_m']} m, max {s['max_cross_track_m']} m")
    ax.set_aspect("equal")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> None:
    from models.checkpoint import DEFAULT_MODEL
    from models.policy import STATE_MODES
    from recordings.replay import ReplayInputError, add_server_arguments, drive_server, server_options
    from recordings.sim_client import ProtocolError, SimulatorClient

    p = argparse.ArgumentParser(prog="bidil-sim", description=__doc__.splitlines()[0])
    p.add_argument("--track", choices=sorted(TRACKS), default="lake")
    p.add_argument("--weather", choices=WEATHERS, default="day")
    p.add_argument("--url", default="ws://127.0.0.1:4567")
    p.add_argument("--model", type=Path, nargs="?", const=DEFAULT_MODEL,
                   help="start bidil-drive with this model first (alone: the shipped default)")
    p.add_argument("--expert", action="store_true", help="drive with the pure-pursuit expert, no server")
    p.add_argument("--record", type=Path, metavar="DIR", help="write what is driven as a Udacity recording")
    p.add_argument("--laps", type=float, default=1.0)
    p.add_argument("--speed", type=float, default=12.0, help="set speed, mph (for --model and --expert)")
    p.add_argument("--max-time", type=float, default=600.0, help="simulated seconds at most")
    p.add_argument("--realtime", action="store_true")
    p.add_argument("--report", type=Path, metavar="DIR", help="folder for sim.json and path.png (default ./sim_<track>_<weather>)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--state", choices=STATE_MODES, default="auto", help="passed to bidil-drive (--model)")
    add_server_arguments(p)
    a = p.parse_args(argv)
    track = TRACKS[a.track]
    report = a.report or Path.cwd() / f"sim_{a.track}_{a.weather}"
    recorder = None
    try:
        if report.exists() and any(report.iterdir()):
            raise ReplayInputError(f"{report} is not empty; choose another --report folder")
        if a.record:
            from recordings.driving_log import DrivingLogWriter

            recorder = DrivingLogWriter(a.record)
        if a.expert:
            rep = drive(track, a.weather, a.laps, expert_control(track, a.speed, a.seed), a.max_time, a.realtime,
                        recorder, a.seed)
        else:
            with contextlib.ExitStack() as stack:
                url = a.url
                if a.model is not None:
                    if not a.model.exists():
                        raise ReplayInputError(f"{a.model}: no such model file")
                    clock = [] if a.realtime else ["--fixed-dt", f"{1 / FRAME_HZ:.6f}"]  # simulated, not wall, time
                    url = stack.enter_context(
                        drive_server([str(a.model), "--speed", str(a.speed), *clock, "--state", a.state,
                                      *server_options(a)])).url
                client = stack.enter_context(SimulatorClient(url))
                client.recv_reply()
                rep = drive(track, a.weather, a.laps, server_control(client), a.max_time, a.realtime, recorder, a.seed)
    except (ReplayInputError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2)
    except ProtocolError as e:
        print(f"protocol error: {e}", file=sys.stderr)
        raise SystemExit(1)
    finally:
        if recorder is not None:
            recorder.close()
    summary = rep.summary()
    report.mkdir(parents=True, exist_ok=True)
    (report / "sim.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot_path(track, rep, report / "path.png")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
