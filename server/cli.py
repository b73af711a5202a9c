"""bidil-drive: argument parsing and start-up only; the work is in server.app."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from models.checkpoint import ModelFileError
from models.defaults import BACKENDS, DEFAULT_MODEL
from models.cli import fail
from models.onnx_step import load_backend
from models.policy import STATE_MODES, default_state_mode
from models.threads import add_threads_argument, use_step_threads
from recordings.logs.driving_log import DrivingLogError


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="bidil-drive", description="Drive the Udacity simulator with a model file.")
    p.add_argument("model", nargs="?", type=Path, help="model file (default: the shipped cnn_dncp_v2)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=4567)
    p.add_argument("--speed", type=float, default=9.0, help="set speed, mph (default 9)")
    p.add_argument("--slowdown", type=float, default=0.0,
                   help="fraction of the set speed shed at full steering, 0..1 (default 0)")
    p.add_argument("--state", choices=STATE_MODES, default="auto",
                   help="keep the LTC state across frames, or reset it every frame (the paper); auto (default): "
                        "keep for models trained with state (sequence mode), reset for per-frame models")
    p.add_argument("--record", type=Path, metavar="DIR", help="write a Udacity-format recording of the drive")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="auto (default): onnxruntime on the CPU where it is installed (faster at batch 1), else "
                        "torch; a .pt model is exported to ONNX once and cached, an .onnx model needs onnxruntime")
    add_threads_argument(p)
    p.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                   help="a browser origin (scheme://host:port) allowed to open Socket.IO connections besides "
                        "this server's own; repeatable (default: same origin only)")
    p.add_argument("--fixed-dt", type=float, metavar="SECONDS",
                   help="feed the model this time between frames instead of the wall clock: for simulators that "
                        "run faster than real time and wait for each reply (bidil-sim passes 1/15); only manual mode "
                        "and a reconnect then reset the state, never a wall-clock stall")
    p.add_argument("--sim-clock", action="store_true",
                   help="take the time between frames from the telemetry's sim_time field (seconds), which "
                        "bidil-replay sends for irregular frames; the Udacity simulator sends none")
    p.add_argument("--stats-every", type=float, default=10.0, metavar="SECONDS",
                   help="period of the per-session frames/s and latency log line (default 10)")
    p.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    return p.parse_args(argv)


def main(argv=None) -> None:
    a = parse_args(argv)
    logging.basicConfig(level=a.log_level, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
                        stream=sys.stderr)
    for noisy in ("engineio", "socketio", "werkzeug"):
        logging.getLogger(noisy).setLevel(max(logging.WARNING, logging.getLogger().level))
    from models.policy import resolve_device
    from server.app import DriveConfig, DriveServer

    model = a.model
    if model is None:
        model = DEFAULT_MODEL
        if not model.exists():
            fail(f"no MODEL given and no default model at {model}; pass a model file (see bidil-import)")
    if not 0.0 <= a.slowdown <= 1.0:
        fail("--slowdown must be in [0, 1]")
    if a.fixed_dt is not None and not 0 < a.fixed_dt <= 1:
        fail("--fixed-dt must be in (0, 1] seconds")
    if a.fixed_dt is not None and a.sim_clock:
        fail("--fixed-dt and --sim-clock both set the time between frames: give one")
    if not 0 <= a.port < 65536:
        fail("--port must be in 0..65535 (0: any free port)")
    try:
        device = resolve_device(a.device)
        threads = use_step_threads(a.threads)
        net, record, backend = load_backend(model, a.backend, device, threads)
        config = DriveConfig(set_speed_mph=a.speed, slowdown=a.slowdown, state_mode=a.state,
                             record_dir=a.record, device=device, report_every_s=a.stats_every,
                             allowed_origins=tuple(a.allow_origin), fixed_dt_s=a.fixed_dt,
                             sim_clock=a.sim_clock)
        server = DriveServer(net, record, model.name, config)
    except (ModelFileError, DrivingLogError, ValueError) as e:
        fail(str(e))
    log = logging.getLogger("bidil.server")
    if a.host not in ("127.0.0.1", "localhost", "::1"):
        log.warning("listening on %s: any machine that can reach this address can drive this server", a.host)
    import eventlet

    try:
        listener = eventlet.listen((a.host, a.port))
    except OSError as e:
        fail(f"cannot listen on {a.host}:{a.port}: {e.strerror or e}")
    log.info("serving %s (%s, time unit %s) on http://%s:%d, device %s, backend %s, %d thread%s, state %s, "
             "set speed %.1f mph, %s", model, net.arch, record["time_unit"], a.host, listener.getsockname()[1], device,
             backend, threads, "" if threads == 1 else "s",
             default_state_mode(record) if a.state == "auto" else a.state, a.speed,
             "sim-clock dt" if a.sim_clock else "wall-clock dt" if a.fixed_dt is None else f"fixed dt {a.fixed_dt:g} s")
    try:
        server.serve(listener=listener)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
