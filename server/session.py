"""DriveSession: one simulator connection's model state, speed controller, timing and counters."""

from __future__ import annotations

import base64
import binascii
import logging
import math
import time
from collections import deque

import numpy as np

from models.policy import DrivePolicy
from models.preprocess import decode_jpeg, jpeg_size
from server import protocol
from server.controller import PIController
from server.metrics import Metrics

log = logging.getLogger("bidil.session")

SAFE = (0.0, 0.0)  # steering, throttle sent when a frame cannot be used
STALE_AFTER_S = 1.0  # a gap between frames longer than this starts the drive afresh (seconds on the state's clock)


class DriveSession:
    """Turns each telemetry of one connection into exactly one reply.

    ``handle(payload)`` returns ``(event, payload)``: ``("manual", {})`` for manual mode, else
    ``("steer", {...})`` with the model's steering and the controller's throttle, or a safe
    control (0, 0) plus one warning line when the frame cannot be used. It never raises.

    The model's state is never stale. A connection starts from the zero state. After manual mode
    (the simulator's menu, or a human driving) and after a gap of more than STALE_AFTER_S
    between frames (a pause, a stall), the next frame starts from the zero state again, with the
    controller's integral cleared, and one log line says why. Shorter gaps age the state by the
    elapsed time, clamped to models.policy.DT_RANGE_S.

    The state's time, which the gap rule reads too, is the wall clock, or `fixed_dt_s` between
    frames, or with `sim_clock` the telemetry's "sim_time" field (a mock simulator's simulated
    seconds: gaps, pauses and stalls in simulated time count as they would in real time). With
    `fixed_dt_s` every gap is that fixed time, so only manual mode and a reconnect start afresh:
    a simulator that waits for each reply does not move while the server or the machine stalls.
    Frames/s and the periodic report stay on the wall clock.
    """

    def __init__(self, sid: str, policy: DrivePolicy, controller: PIController, recorder=None,
                 report_every_s: float = 10.0, metrics: Metrics | None = None, clock=time.monotonic,
                 fixed_dt_s: float | None = None, sim_clock: bool = False) -> None:
        self.sid = sid
        self.fixed_dt_s = fixed_dt_s
        self.sim_clock = sim_clock
        self.metrics = metrics or Metrics()
        self.policy = policy
        self.controller = controller
        self.recorder = recorder
        self.clock = clock
        self.report_every_s = report_every_s
        self.connected_at = clock()
        self.frames = 0      # telemetry answered with a model steer
        self.manual = 0      # null / {} telemetry
        self.errors = 0      # telemetry answered with a safe control
        self.decimal_mark = "."
        self.last = {"steering": 0.0, "throttle": 0.0, "speed": 0.0}
        self.latencies_ms: deque[float] = deque(maxlen=2000)
        self.frame_times: deque[float] = deque(maxlen=100)
        self.last_jpeg: bytes | None = None  # the latest camera frame, for the dashboard
        self._last_frame_t: float | None = None
        self._paused = False  # manual telemetry since the last frame
        self._report_t = self.connected_at
        self._report_frames = 0

    def reset(self) -> None:
        """A new drive: zero hidden state, zero integral, no previous frame."""
        self.policy.reset()
        self.controller.reset()
        self._last_frame_t = None

    def safe(self, reason: str) -> tuple[str, dict]:
        """The safe control, counted and logged once."""
        self.errors += 1
        self.metrics.errors += 1
        log.warning("%s: bad telemetry (%s): sent steering 0, throttle 0", self.sid, reason)
        return "steer", protocol.steer_payload(*SAFE, self.decimal_mark)

    def handle(self, payload) -> tuple[str, dict]:
        start = time.perf_counter()
        try:
            telemetry = protocol.decode_telemetry(payload)
        except protocol.TelemetryError as e:
            return self.safe(str(e))
        if telemetry is None:
            self.manual += 1
            self.metrics.manual += 1
            self._paused = True
            return "manual", {}
        self.decimal_mark = telemetry.decimal_mark
        try:
            jpeg = base64.b64decode(telemetry.image_b64, validate=True)
        except (binascii.Error, ValueError):
            return self.safe("field 'image' is not valid base64")
        try:
            width, height = jpeg_size(jpeg)  # before decoding: a tiny file may declare a huge image
        except ValueError as e:
            return self.safe(f"field 'image': {e}")
        frame_hw = tuple(self.policy.spec["frame_hw"])  # the camera size the model's preprocessing takes
        if (height, width) != frame_hw:
            return self.safe(f"image is {width}x{height}, expected {frame_hw[1]}x{frame_hw[0]}")
        try:
            frame = decode_jpeg(jpeg)
        except ValueError:
            return self.safe("field 'image' is not a decodable JPEG")
        if frame.shape[:2] != frame_hw:
            return self.safe(f"image decodes to {frame.shape[1]}x{frame.shape[0]}, expected {frame_hw[1]}x{frame_hw[0]}")
        if self.sim_clock and telemetry.sim_time_s is None:
            return self.safe("no field 'sim_time': --sim-clock takes the time from a mock simulator's telemetry "
                             "(bidil-replay); the Udacity simulator sends none")
        wall = self.clock()
        now = telemetry.sim_time_s if self.sim_clock else wall  # the time the state ages by
        gap = None if self._last_frame_t is None else (self.fixed_dt_s or now - self._last_frame_t)
        if gap is not None and (self._paused or gap > STALE_AFTER_S):
            why = "after manual mode" if self._paused else f"after a {gap:.1f} s gap"
            log.info("%s: state reset %s", self.sid, why)
            self.reset()
        self._paused = False
        elapsed = None if self._last_frame_t is None else gap
        self._last_frame_t = now
        try:
            steering = self.policy.step(frame, elapsed)
        except Exception as e:  # the reply must go out whatever the model does
            return self.safe(f"model failed: {type(e).__name__}: {e}")
        if not math.isfinite(steering):
            return self.safe("model returned NaN; state reset")
        steering = max(-1.0, min(1.0, steering))
        throttle = self.controller.update(telemetry.speed_mph, steering)
        if self.recorder is not None:
            try:
                self.recorder.write(jpeg, steering, throttle, telemetry.speed_mph)
            except OSError as e:
                log.error("%s: recording failed: %s", self.sid, e)
        self.frames += 1
        self.last = {"steering": steering, "throttle": throttle, "speed": telemetry.speed_mph}
        self.last_jpeg = jpeg
        latency_s = time.perf_counter() - start
        self.latencies_ms.append(latency_s * 1e3)
        self.frame_times.append(wall)
        self.metrics.observe_frame(latency_s)
        self._maybe_report(wall)
        return "steer", protocol.steer_payload(steering, throttle, self.decimal_mark)

    def latency_percentiles(self) -> tuple[float, float]:
        """Server-side p50 and p99 of the recent frames, in ms (NaN before the first frame)."""
        if not self.latencies_ms:
            return float("nan"), float("nan")
        p50, p99 = np.percentile(np.fromiter(self.latencies_ms, float), [50, 99])
        return float(p50), float(p99)

    def frames_per_s(self) -> float:
        """Recent frame rate (the last 100 frames)."""
        if len(self.frame_times) < 2 or self.frame_times[-1] == self.frame_times[0]:
            return 0.0
        return (len(self.frame_times) - 1) / (self.frame_times[-1] - self.frame_times[0])

    def status(self, recent: int = 120) -> dict:
        """What the dashboard shows of this session."""
        p50, p99 = self.latency_percentiles()
        return {"sid": self.sid, "frames": self.frames, "errors": self.errors, "manual": self.manual,
                "frames_per_s": round(self.frames_per_s(), 2), **{k: round(v, 4) for k, v in self.last.items()},
                "latency_ms_p50": None if math.isnan(p50) else round(p50, 3),
                "latency_ms_p99": None if math.isnan(p99) else round(p99, 3),
                "recent_latency_ms": [round(x, 3) for x in list(self.latencies_ms)[-recent:]],
                "connected_s": round(self.clock() - self.connected_at, 1), "state_mode": self.policy.state_mode}

    def _maybe_report(self, now: float) -> None:
        if now - self._report_t < self.report_every_s:
            return
        fps = (self.frames - self._report_frames) / (now - self._report_t)
        p50, p99 = self.latency_percentiles()
        log.info("%s: %d frames, %.1f frames/s, server latency p50 %.2f ms p99 %.2f ms, %d bad, %d manual",
                 self.sid, self.frames, fps, p50, p99, self.errors, self.manual)
        self._report_t, self._report_frames = now, self.frames
