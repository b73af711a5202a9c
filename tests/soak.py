"""Soak: 20,000 frames through one bidil-drive session.

    .venv/bin/python tests/soak.py [--frames 20000]      (.ci/run calls it; exit 1 on failure)

It gates only on what cannot flake on a shared machine:
- every telemetry is answered exactly once, with a model steer (no safe-control replies, no
  extra or missing replies, and the server's /metrics counts the same frames and no errors);
- the server logs no error or traceback and stays up;
- its RSS grows less than 20 MB from frame 1,000 (after warm-up) to the end.

Latency (p50, p99 per 1,000-frame block, the drift between the first and last blocks) is printed
as a figure, never asserted: on a 2-core CI machine one scheduling hiccup moves a p99 by 2x.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

RSS_GROWTH_MB = 20.0
BLOCK = 1000  # frames per latency block


def metric(text: str, name: str) -> float:
    """A counter's value from Prometheus text exposition."""
    for line in text.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[1])
    raise KeyError(name)


def latency_report(rtt_ms: np.ndarray, block: int = BLOCK) -> list[str]:
    """Lines of latency figures (ms): overall p50/p99 and the per-block p99s' median and drift."""
    blocks = [rtt_ms[i:i + block] for i in range(0, len(rtt_ms) - block + 1, block)] or [rtt_ms]
    p99 = np.array([np.percentile(b, 99) for b in blocks])
    half = max(1, len(p99) // 2)
    return [f"round trip p50 {np.percentile(rtt_ms, 50):.2f} ms, p99 {np.percentile(rtt_ms, 99):.2f} ms",
            f"p99 per {block}-frame block: median {np.median(p99):.2f} ms, min {p99.min():.2f}, max {p99.max():.2f}; "
            f"median of the first half {np.median(p99[:half]):.2f} ms, of the second half {np.median(p99[half:]):.2f} ms "
            "(a figure, not a gate)"]


def main() -> int:
    import time

    import requests
    import torch

    from models.checkpoint import save_model
    from models.nets import DriveNet
    from recordings.logs.driving_log import read_driving_log
    from recordings.sim_client import ProtocolError, SimulatorClient
    from tests.conftest import ROOT, start_server
    from tests.test_reliability import rss_mb

    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=20_000)
    a = p.parse_args()
    torch.manual_seed(0)
    model = save_model(Path("/tmp/bidil-soak-v2.pt"), DriveNet("cnn_dncp_v2").eval(), overwrite=True)
    frames = [f.center.read_bytes() for f in read_driving_log(ROOT / "recordings" / "sample").frames]
    rtt, rss, kinds, extra = [], {}, {}, 0
    with start_server(str(model), "--state", "keep") as server:
        start = time.monotonic()
        with SimulatorClient(server.url) as c:
            c.recv_reply()  # the server's answer to the connect
            for i in range(a.frames):
                t = time.perf_counter()
                c.send_telemetry(0.0, 0.2, 9.0, frames[i % len(frames)])
                kind, _ = c.recv_reply()
                rtt.append((time.perf_counter() - t) * 1e3)
                kinds[kind] = kinds.get(kind, 0) + 1
                if i + 1 in (1000, a.frames) or (i + 1) % 5000 == 0:
                    rss[i + 1] = rss_mb(server.proc.pid)
            wall = time.monotonic() - start
            c.timeout_s = 1.0  # nothing more may come: one reply per telemetry
            try:
                while True:
                    c.recv_reply()
                    extra += 1
            except ProtocolError:
                pass
        metrics = requests.get(server.http + "/metrics", timeout=10).text
        alive = server.proc.poll() is None
        bad_lines = [line for line in server.lines if "ERROR" in line or "Traceback" in line]
    rtt = np.array(rtt)
    growth = rss[a.frames] - rss[min(1000, a.frames)]
    answered, errors = metric(metrics, "bidil_frames_total"), metric(metrics, "bidil_errors_total")
    print(f"soak: {a.frames} frames in one session, {a.frames / wall:.0f} frames/s")
    print("| frames | server RSS MB |")
    print("|---|---|")
    for k, v in sorted(rss.items()):
        print(f"| {k} | {v:.1f} |")
    for line in latency_report(rtt):
        print(line)
    checks = {
        f"every telemetry answered once with a steer ({kinds.get('steer', 0)} steers, {extra} extra replies)":
            kinds.get("steer", 0) == a.frames and extra == 0,
        f"server counted {answered:.0f} frames, {errors:.0f} errors": answered == a.frames and errors == 0,
        f"server up, {len(bad_lines)} error lines in its log": alive and not bad_lines,
        f"RSS growth after warm-up {growth:+.1f} MB (limit {RSS_GROWTH_MB:.0f})": growth < RSS_GROWTH_MB,
    }
    for what, ok in checks.items():
        print(f"{what}: {'ok' if ok else 'FAIL'}")
    for line in bad_lines[:5]:
        print("  server:", line)
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
