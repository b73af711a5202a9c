"""Server-wide counters and a latency histogram, rendered in the Prometheus text format."""

from __future__ import annotations

import bisect
import time

# server-side latency buckets, seconds (telemetry in -> reply handed to the socket)
BUCKETS_S = (0.001, 0.002, 0.003, 0.005, 0.0075, 0.01, 0.02, 0.05, 0.1, 0.25, 1.0)


class Metrics:
    """Totals over the server's life (sessions come and go; these do not reset)."""

    def __init__(self) -> None:
        self.started = time.time()
        self.frames = 0
        self.errors = 0
        self.manual = 0
        self.connects = 0
        self.bucket_counts = [0] * (len(BUCKETS_S) + 1)  # the last is +Inf
        self.latency_sum_s = 0.0

    def observe_frame(self, latency_s: float) -> None:
        self.frames += 1
        self.latency_sum_s += latency_s
        self.bucket_counts[bisect.bisect_left(BUCKETS_S, latency_s)] += 1

    def render(self, sessions: int) -> str:
        """The Prometheus text exposition format, version 0.0.4."""
        lines = [
            "# HELP bidil_frames_total Telemetry frames answered with a model steer.",
            "# TYPE bidil_frames_total counter", f"bidil_frames_total {self.frames}",
            "# HELP bidil_errors_total Telemetry answered with a safe control (bad input or model failure).",
            "# TYPE bidil_errors_total counter", f"bidil_errors_total {self.errors}",
            "# HELP bidil_manual_total Manual-mode telemetry (null or {}) answered with manual.",
            "# TYPE bidil_manual_total counter", f"bidil_manual_total {self.manual}",
            "# HELP bidil_connections_total Simulator connections accepted.",
            "# TYPE bidil_connections_total counter", f"bidil_connections_total {self.connects}",
            "# HELP bidil_sessions Connected simulators.",
            "# TYPE bidil_sessions gauge", f"bidil_sessions {sessions}",
            "# HELP bidil_uptime_seconds Seconds since the server started.",
            "# TYPE bidil_uptime_seconds gauge", f"bidil_uptime_seconds {time.time() - self.started:.3f}",
            "# HELP bidil_latency_seconds Server-side time from telemetry to steer.",
            "# TYPE bidil_latency_seconds histogram",
        ]
        cumulative = 0
        for bound, count in zip(BUCKETS_S, self.bucket_counts):
            cumulative += count
            lines.append(f'bidil_latency_seconds_bucket{{le="{bound}"}} {cumulative}')
        lines.append(f'bidil_latency_seconds_bucket{{le="+Inf"}} {self.frames}')
        lines.append(f"bidil_latency_seconds_sum {self.latency_sum_s:.6f}")
        lines.append(f"bidil_latency_seconds_count {self.frames}")
        return "\n".join(lines) + "\n"
