"""Benchmark the drive server (a script that prints tables; not a test).

    .venv/bin/python tests/bench_server.py [--frames 1000] [--model MODEL.pt]

In one run, on loopback, with the simulator's exact bytes (recordings.sim_client):
1. round trip telemetry -> steer through `bidil-drive` serving cnn_dncp_v2, one-loop client;
2. the same client against a do-nothing server on the same stack (python-socketio 5 +
   eventlet + the simulator-compatible layer) that answers every telemetry with a fixed steer;
3. in-process decode (base64 + JPEG) + preprocess + model step, no network;
4. sustained frames/s with 2 clients driving at once.
Overhead = (1) - ((2) + (3)), all at p50.
"""

from __future__ import annotations

import argparse
import base64
import platform
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def null_server(host: str, port: int) -> None:
    """A do-nothing drive server on the same stack: fixed steer, no decoding, no model."""
    import eventlet
    import eventlet.wsgi
    import socketio

    from server import eventlet_ws, protocol
    from server.sim_compat import SimulatorCompatibleServer

    eventlet_ws.install()  # the same stack as bidil-drive

    sio = SimulatorCompatibleServer(async_mode="eventlet", async_handlers=False, always_connect=True)
    reply = protocol.steer_payload(0.0, 0.0)
    sio.on("connect", lambda sid, environ, auth=None: sio.emit("steer", reply, to=sid))
    sio.on("telemetry", lambda sid, *args: sio.emit("steer", reply, to=sid))
    listener = eventlet.listen((host, port))
    # the start line recordings.replay.drive_server waits for, as bidil-drive writes it
    print(f"serving null on http://{host}:{listener.getsockname()[1]}, fixed steer", file=sys.stderr, flush=True)
    eventlet.wsgi.server(listener, socketio.WSGIApp(sio), log_output=False)


def round_trips(url: str, frames: list[bytes], n: int) -> np.ndarray:
    from recordings.sim_client import SimulatorClient

    out = []
    with SimulatorClient(url) as c:
        c.recv_reply()
        for i in range(n + 20):
            t = time.perf_counter()
            c.send_telemetry(0.0, 0.2, 9.0, frames[i % len(frames)])
            c.recv_reply()
            if i >= 20:  # warm-up
                out.append(time.perf_counter() - t)
    return np.array(out) * 1e3


def in_process(model: Path, frames: list[bytes], n: int) -> np.ndarray:
    import torch

    from models.checkpoint import load_model
    from models.policy import DrivePolicy
    from models.preprocess import decode_jpeg

    net, rec = load_model(model)
    policy = DrivePolicy(net, rec)
    b64 = [base64.b64encode(f).decode() for f in frames]
    out = []
    for i in range(n + 20):
        t = time.perf_counter()
        policy.step(decode_jpeg(base64.b64decode(b64[i % len(b64)], validate=True)), 0.05)
        if i >= 20:
            out.append(time.perf_counter() - t)
    del torch
    return np.array(out) * 1e3


def sustained(url: str, frames: list[bytes], seconds: float = 5.0, clients: int = 2) -> float:
    counts = [0] * clients

    def loop(k):
        from recordings.sim_client import SimulatorClient

        with SimulatorClient(url) as c:
            c.recv_reply()
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                c.send_telemetry(0.0, 0.2, 9.0, frames[counts[k] % len(frames)])
                c.recv_reply()
                counts[k] += 1

    threads = [threading.Thread(target=loop, args=(k,)) for k in range(clients)]
    [t.start() for t in threads]
    [t.join() for t in threads]
    return sum(counts) / seconds


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=1000)
    p.add_argument("--model", type=Path)
    p.add_argument("--null-server", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--host", default="127.0.0.1", help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.null_server:
        return null_server(a.host, a.port)

    import torch

    from models.checkpoint import save_model
    from models.nets import DriveNet
    from recordings.replay import drive_server
    from tests.conftest import UDACITY, synthetic_jpeg

    lake = sorted((UDACITY / "lake_curves" / "IMG").glob("center_*.jpg"))[:200]
    frames = [f.read_bytes() for f in lake] or [synthetic_jpeg(i) for i in range(50)]
    model = a.model
    if model is None:
        torch.manual_seed(0)
        model = save_model(Path("/tmp/bidil-bench-v2.pt"), DriveNet("cnn_dncp_v2").eval(), overwrite=True)
    with drive_server([str(model)]) as drive, \
            drive_server(["--null-server"], command=[sys.executable, __file__]) as null:
        rt = round_trips(drive.url, frames, a.frames)
        rt_null = round_trips(null.url, frames, a.frames)
        local = in_process(model, frames, a.frames)
        fps2 = sustained(drive.url, frames)
    print(f"machine: {platform.machine()}, {__import__('os').cpu_count()} cores, torch {torch.__version__}, "
          f"frames: {'lake_curves JPEGs' if lake else 'synthetic JPEGs'}, {a.frames} per measurement\n")
    print("| measurement | p50 ms | p99 ms |")
    print("|---|---|---|")
    for name, t in (("round trip, bidil-drive cnn_dncp_v2", rt), ("round trip, do-nothing server", rt_null),
                    ("in-process decode+preprocess+step", local)):
        print(f"| {name} | {np.percentile(t, 50):.2f} | {np.percentile(t, 99):.2f} |")
    overhead = np.percentile(rt, 50) - (np.percentile(rt_null, 50) + np.percentile(local, 50))
    print(f"\noverhead over (null server + in-process step), p50: {overhead:.2f} ms")
    print(f"sustained with 2 clients: {fps2:.0f} frames/s")


if __name__ == "__main__":
    main()
