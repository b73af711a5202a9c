"""The drive server: Socket.IO events in, one reply per telemetry out, one session per connection.

``DriveServer`` owns the loaded model, the sessions (keyed by Socket.IO sid, never module
globals), the python-socketio server and the WSGI app that eventlet serves. Handlers are a
line or two that call the connection's DriveSession.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import warnings

warnings.filterwarnings("ignore", message=r"(?s).*Eventlet is deprecated")  # the user's chosen server
import eventlet  # noqa: E402
import eventlet.wsgi  # noqa: E402
import socketio
from flask import Flask, Response, abort, jsonify, send_from_directory

from models.nets import DriveNet
from models.policy import DrivePolicy
from recordings.logs.driving_log import DrivingLogWriter
from server import protocol
from server import eventlet_ws
from server.controller import PIController
from server.metrics import Metrics
from server.session import SAFE, DriveSession
from server.sim_compat import SimulatorCompatibleServer

log = logging.getLogger("bidil.server")
eventlet_ws.install()
DASHBOARD = Path(__file__).resolve().parent / "dashboard"


@dataclass
class DriveConfig:
    """How to drive. Speeds in mph; slowdown is the fraction of set speed shed at |steering| 1."""

    set_speed_mph: float = 9.0
    kp: float = 0.1
    ki: float = 0.002
    slowdown: float = 0.0
    state_mode: str = "auto"
    record_dir: Path | None = None
    device: str = "cpu"
    report_every_s: float = 10.0
    max_image_chars: int = protocol.MAX_IMAGE_CHARS
    allowed_origins: tuple[str, ...] = ()  # browser origins admitted besides the server's own
    fixed_dt_s: float | None = None  # feed this elapsed time instead of the wall clock (fast simulators)
    sim_clock: bool = False  # the time from the telemetry's "sim_time" field (mock simulators)


class DriveServer:
    def __init__(self, net: DriveNet, record: dict, model_name: str, config: DriveConfig | None = None) -> None:
        config = config or DriveConfig()
        self.net = net.to(config.device).eval()
        self.record = record
        self.model_name = model_name
        self.config = config
        self.started = time.time()
        self.sessions: dict[str, DriveSession] = {}
        self.metrics = Metrics()
        self.recorder = DrivingLogWriter(config.record_dir) if config.record_dir else None
        if self.recorder is not None:
            how = (f"adding to the existing recording of {self.recorder.appended_to} rows"
                   if self.recorder.appended_to is not None else "new recording")
            log.info("recording to %s (%s)", config.record_dir, how)
        self.sio = SimulatorCompatibleServer(
            async_mode="eventlet", async_handlers=False, always_connect=True,
            cors_allowed_origins=self._origin_allowed if config.allowed_origins else None,
            max_event_chars=config.max_image_chars + 4096, on_bad_event=self._on_bad_event)
        self.sio.on("connect", self._on_connect)
        self.sio.on("disconnect", self._on_disconnect)
        self.sio.on("telemetry", self._on_telemetry)
        self.flask = Flask("bidil-drive")
        self.flask.add_url_rule("/healthz", "healthz", self._healthz)
        self.flask.add_url_rule("/metrics", "metrics", self._metrics)
        self.flask.add_url_rule("/", "dashboard", lambda: send_from_directory(DASHBOARD, "index.html"))
        self.flask.add_url_rule("/dashboard/<path:name>", "assets", lambda name: send_from_directory(DASHBOARD, name))
        self.flask.add_url_rule("/api/state", "state", self._state)
        self.flask.add_url_rule("/api/frame/<sid>.jpg", "frame", self._frame)
        self.wsgi = socketio.WSGIApp(self.sio, self.flask)

    def _origin_allowed(self, origin, environ) -> bool:
        """Browser origin policy: the server's own origin and --allow-origin ones. Clients that
        send no Origin header (the simulator, python clients) are not browsers and always pass."""
        own = f"{environ.get('wsgi.url_scheme', 'http')}://{environ.get('HTTP_HOST', '')}"
        return origin is None or origin == own or origin in self.config.allowed_origins

    # Socket.IO handlers
    def _on_connect(self, sid, environ, auth=None):
        session = DriveSession(sid, DrivePolicy(self.net, self.record, self.config.state_mode, self.config.device),
                               PIController(self.config.set_speed_mph, self.config.kp, self.config.ki,
                                            self.config.slowdown),
                               self.recorder, self.config.report_every_s, self.metrics, fixed_dt_s=self.config.fixed_dt_s,
                               sim_clock=self.config.sim_clock)
        self.sessions[sid] = session
        self.metrics.connects += 1
        log.info("%s: connected from %s (%d sessions)", sid, environ.get("REMOTE_ADDR", "?"), len(self.sessions))
        self.sio.emit("steer", protocol.steer_payload(*SAFE), to=sid)  # starts the simulator's loop

    def _on_disconnect(self, sid, reason=None):
        s = self.sessions.pop(sid, None)
        if s is not None:
            log.info("%s: disconnected (%s) after %d frames, %d bad, %d manual (%d sessions)",
                     sid, reason, s.frames, s.errors, s.manual, len(self.sessions))

    def _on_telemetry(self, sid, *args):
        session = self.sessions.get(sid)
        if session is not None:
            self.sio.emit(*session.handle(args[0] if args else {"missing": True}), to=sid)

    def _on_bad_event(self, sid, reason):
        session = self.sessions.get(sid)
        if session is not None:
            self.sio.emit(*session.safe(reason), to=sid)

    # HTTP
    def _healthz(self):
        return jsonify(status="ok", model=self.model_name, arch=self.net.arch, sessions=len(self.sessions),
                       uptime_s=round(time.time() - self.started, 3))

    def _metrics(self):
        return Response(self.metrics.render(len(self.sessions)), mimetype="text/plain; version=0.0.4")

    def _state(self):
        return jsonify(model=self.model_name, arch=self.net.arch, time_unit=self.record["time_unit"],
                       uptime_s=round(time.time() - self.started, 1), frames=self.metrics.frames,
                       errors=self.metrics.errors, set_speed_mph=self.config.set_speed_mph,
                       sessions=[s.status() for s in list(self.sessions.values())])

    def _frame(self, sid):
        s = self.sessions.get(sid)
        if s is None or s.last_jpeg is None:
            abort(404)
        return Response(s.last_jpeg, mimetype="image/jpeg", headers={"Cache-Control": "no-store"})

    def serve(self, host: str = "127.0.0.1", port: int = 4567, listener=None) -> None:
        """Serve until interrupted (eventlet WSGI server)."""
        listener = listener or eventlet.listen((host, port))
        eventlet.wsgi.server(listener, self.wsgi, log_output=False, log=_QuietLog())

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()


class _QuietLog:
    """eventlet.wsgi's access log, sent to logging at debug level."""

    def write(self, msg: str) -> None:
        logging.getLogger("bidil.http").debug(msg.rstrip())
