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
import sys
from pathlib import Path

import numpy as np

from recordings.worlds.synthetic.render import WEATHERS
from recordings.worlds.synthetic.track import TRACKS, Track
from recordings.worlds.synthetic.world import FRAME_HZ, DriveReport, drive_track, expert_control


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
    from models.defaults import DEFAULT_MODEL
    from models.policy import STATE_MODES
    from recordings.replay import ReplayInputError, add_server_arguments, drive_server, server_options
    from recordings.driver import server_control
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
            from recordings.logs.driving_log import DrivingLogWriter

            recorder = DrivingLogWriter(a.record)
        if a.expert:
            rep = drive_track(track, a.weather, a.laps, expert_control(track, a.speed, a.seed), a.max_time, a.realtime,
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
                rep = drive_track(track, a.weather, a.laps, server_control(client), a.max_time, a.realtime, recorder,
                                  a.seed)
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
