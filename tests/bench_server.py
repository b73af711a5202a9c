"""Benchmark the drive server (a script that prints tables; not a test).

    .venv/bin/python tests/bench_server.py [--frames 1000] [--model MODEL.pt]

In one run, on loopback, with the simulator's exact bytes (recordings.sim_client):
1. round trip telemetry -> steer through `bidil-drive` serving cnn_dncp_v2, one-loop client;
2. the same client against a do-nothing server on the same stack (python-socketio 5 +
   eventlet + the simulator-compatible layer) that answers every telemetry with a fixed steer;
3. in-process decode (base64 + JPEG) + preprocess + model step, no network;
4. sustained frames/s with 2 clients driving at once.
Overhead = (1) - ((2) + (3)), all at p50.

    .venv/bin/python tests/bench_server.py --load [--frames 600]

The simulator shares the CPU: the servers below, each with 1 and with 2 simulators connected
(lock-step clients sending the simulator's bytes), quiet and with one core kept busy by a Python
busy loop (standing in for the simulator's renderer). Per row: round-trip p50, p95 and p99,
frames/s over all clients, and the server's CPU time per frame (utime + stime from /proc).
Servers: bidil-drive as it was before the thread policy (torch, torch's default of one thread per
core), bidil-drive's default (backend auto, 1 thread), each backend alone at 1 thread, and the
do-nothing server. Conditions take turns per server, so drift hits them alike.

`--json OUT.json` also writes the printed tables there with the commit, date, machine and
command (models/results.py).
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

from models.results import PrintedTables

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


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process, seconds."""
    import os

    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def lockstep_clients(url: str, frames: list[bytes], n: int, clients: int) -> tuple[np.ndarray, float]:
    """`clients` simulators driving at once, n frames each after 20 of warm-up: (round trips ms, wall s)."""
    from recordings.sim_client import SimulatorClient

    times: list[list[float]] = [[] for _ in range(clients)]
    barrier = threading.Barrier(clients + 1)
    done = threading.Barrier(clients + 1)

    def loop(k):
        with SimulatorClient(url) as c:
            c.recv_reply()
            for i in range(20):
                c.send_telemetry(0.0, 0.2, 9.0, frames[i % len(frames)])
                c.recv_reply()
            barrier.wait()
            for i in range(n):
                t = time.perf_counter()
                c.send_telemetry(0.0, 0.2, 9.0, frames[(i + 7 * k) % len(frames)])
                c.recv_reply()
                times[k].append(time.perf_counter() - t)
            done.wait()

    threads = [threading.Thread(target=loop, args=(k,)) for k in range(clients)]
    [t.start() for t in threads]
    barrier.wait()
    start = time.perf_counter()
    done.wait()
    wall = time.perf_counter() - start
    [t.join() for t in threads]
    return np.concatenate([np.array(t) for t in times]) * 1e3, wall


def busy_core():
    """A Python busy loop on one core (the simulator's stand-in); terminate() it when done."""
    import subprocess

    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def load_benchmark(frames: list[bytes], model: Path, n: int) -> None:
    import os

    import torch

    from recordings.replay import drive_server

    servers = {
        "bidil-drive before (torch, torch's default threads)": [str(model), "--backend", "torch",
                                                                "--threads", str(torch.get_num_threads())],
        "bidil-drive default (backend auto, 1 thread)": [str(model)],
        "bidil-drive --backend torch (1 thread)": [str(model), "--backend", "torch"],
        "bidil-drive --backend onnxruntime (1 thread)": [str(model), "--backend", "onnxruntime"],
        "do-nothing server": None,
    }
    if torch.cuda.is_available():
        servers["bidil-drive --device cuda (torch)"] = [str(model), "--device", "cuda", "--backend", "torch"]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}; "
          f"model {model.name}; {n} frames per client per row; busy = one Python busy loop\n")
    print("| server | load | simulators | p50 ms | p95 ms | p99 ms | frames/s | server CPU ms/frame |")
    print("|---|---|---|---|---|---|---|---|")
    for name, args in servers.items():
        cm = (drive_server(["--null-server"], command=[sys.executable, __file__]) if args is None
              else drive_server(args))
        with cm as server:
            for clients in (1, 2):
                for load in ("quiet", "busy"):
                    hog = busy_core() if load == "busy" else None
                    try:
                        time.sleep(0.3 if hog else 0)
                        cpu0 = cpu_seconds(server.proc.pid)
                        rt, wall = lockstep_clients(server.url, frames, n, clients)
                        cpu = cpu_seconds(server.proc.pid) - cpu0
                    finally:
                        if hog:
                            hog.terminate()
                            hog.wait()
                    p50, p95, p99 = np.percentile(rt, [50, 95, 99])
                    print(f"| {name} | {load} | {clients} | {p50:.2f} | {p95:.2f} | {p99:.2f} | "
                          f"{len(rt) / wall:.0f} | {cpu / len(rt) * 1e3:.2f} |", flush=True)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=1000)
    p.add_argument("--load", action="store_true", help="servers quiet and with one core busy, 1 and 2 simulators")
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
    if a.load:
        from models.defaults import DEFAULT_MODEL

        return load_benchmark(frames, a.model or DEFAULT_MODEL, a.frames)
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
    with PrintedTables.from_argv():
        main()
