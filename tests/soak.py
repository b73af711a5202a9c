"""Soak: 20,000 frames through one bidil-drive session; prints RSS and latency figures.

    .venv/bin/python tests/soak.py [--frames 20000]      (.ci/run calls it; exit 1 on failure)

Pass: the server's RSS grows less than 20 MB from frame 1,000 (after warm-up) to the end, and
the round-trip p99 of the last 5,000 frames is within 1.5x (+1 ms) of the first 5,000.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

RSS_GROWTH_MB = 20.0


def main() -> int:
    import time

    import torch

    from models.checkpoint import save_model
    from models.nets import DriveNet
    from recordings.driving_log import read_driving_log
    from recordings.sim_client import SimulatorClient
    from tests.conftest import ROOT, start_server
    from tests.test_reliability import rss_mb

    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=20_000)
    a = p.parse_args()
    torch.manual_seed(0)
    model = save_model(Path("/tmp/bidil-soak-v2.pt"), DriveNet("cnn_dncp_v2").eval(), overwrite=True)
    frames = [f.center.read_bytes() for f in read_driving_log(ROOT / "recordings" / "sample").frames]
    rtt, rss = [], {}
    with start_server(str(model), "--state", "keep") as server:
        start = time.monotonic()
        with SimulatorClient(server.url) as c:
            c.recv_reply()
            for i in range(a.frames):
                t = time.perf_counter()
                c.send_telemetry(0.0, 0.2, 9.0, frames[i % len(frames)])
                c.recv_reply()
                rtt.append((time.perf_counter() - t) * 1e3)
                if i + 1 in (1000, a.frames) or (i + 1) % 5000 == 0:
                    rss[i + 1] = rss_mb(server.proc.pid)
        wall = time.monotonic() - start
    rtt = np.array(rtt)
    block = min(5000, a.frames // 4)
    first, last = np.percentile(rtt[:block], 99), np.percentile(rtt[-block:], 99)
    growth = rss[a.frames] - rss[min(1000, a.frames)]
    print(f"soak: {a.frames} frames in one session, {a.frames / wall:.0f} frames/s")
    print("| frames | server RSS MB |")
    print("|---|---|")
    for k, v in sorted(rss.items()):
        print(f"| {k} | {v:.1f} |")
    print(f"round trip p50 {np.percentile(rtt, 50):.2f} ms; p99 first {block} frames {first:.2f} ms, "
          f"last {block} frames {last:.2f} ms")
    ok_rss = growth < RSS_GROWTH_MB
    ok_p99 = last <= 1.5 * first + 1.0
    print(f"RSS growth after warm-up: {growth:+.1f} MB (limit {RSS_GROWTH_MB:.0f}): {'ok' if ok_rss else 'FAIL'}")
    print(f"p99 stability: {'ok' if ok_p99 else 'FAIL'}")
    return 0 if ok_rss and ok_p99 else 1


if __name__ == "__main__":
    raise SystemExit(main())
