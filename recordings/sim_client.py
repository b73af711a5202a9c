"""SimulatorClient: a raw-WebSocket client that speaks the Udacity simulator's exact bytes.

What the real simulator does, and so what this does (server.protocol has the details):
a direct WebSocket to ``/socket.io/?EIO=4&transport=websocket``; never a ``40``; an Engine.IO
ping ``2`` right after the open and every 25 s; every message over 1016 bytes split into
continuation frames; JSON-string values; pongs ``3`` to the server's pings. The mock simulator
(bidil-replay), the closed-loop simulator and the tests all drive servers through this class.
"""

from __future__ import annotations

import base64
import time
from urllib.parse import urlparse

import websocket
from websocket import ABNF

from server import protocol


class ProtocolError(RuntimeError):
    """The server broke the protocol: no reply in time, a malformed reply, a closed socket."""


class SimulatorClient:
    def __init__(self, url: str = "ws://127.0.0.1:4567", timeout_s: float = 10.0,
                 fragment_bytes: int = protocol.FRAGMENT_BYTES, ping_every_s: float = 25.0) -> None:
        u = urlparse(url)
        if u.scheme not in ("ws", "http") or not u.hostname:
            raise ValueError(f"expected a ws://host:port URL, got {url!r}")
        self.url = f"ws://{u.hostname}:{u.port or 4567}{protocol.PATH}?{protocol.QUERY}"
        self.timeout_s = timeout_s
        self.fragment_bytes = fragment_bytes
        self.ping_every_s = ping_every_s
        self.ws: websocket.WebSocket | None = None
        self.open_packet: str | None = None
        self._last_ping = 0.0
        self.pongs = 0

    def connect(self) -> "SimulatorClient":
        try:
            self.ws = websocket.create_connection(self.url, timeout=self.timeout_s, enable_multithread=False)
        except (OSError, websocket.WebSocketException) as e:
            raise ProtocolError(f"cannot open {self.url}: {e}") from None
        first = self._recv_text()
        if not first.startswith(protocol.EIO_OPEN):
            raise ProtocolError(f"expected the Engine.IO open packet, got {first[:60]!r}")
        self.open_packet = first
        self.ping()
        return self

    def ping(self) -> None:
        self.send_text(protocol.EIO_PING)
        self._last_ping = time.monotonic()

    def send_text(self, text: str) -> None:
        """Send one message, split into continuation frames as the simulator's library does."""
        data = text.encode("utf-8")
        self.send_bytes_as_text(data)

    def send_bytes_as_text(self, data: bytes) -> None:
        """Send bytes in text frames (the bytes need not be valid UTF-8: for fuzzing)."""
        assert self.ws is not None, "connect() first"
        chunks = [data[i:i + self.fragment_bytes] for i in range(0, len(data), self.fragment_bytes)] or [b""]
        try:
            for i, chunk in enumerate(chunks):
                opcode = ABNF.OPCODE_TEXT if i == 0 else ABNF.OPCODE_CONT
                frame = ABNF(fin=int(i == len(chunks) - 1), opcode=opcode, data=chunk)
                self.ws.send_frame(frame)
        except (OSError, websocket.WebSocketException) as e:
            raise ProtocolError(f"send failed: {e}") from None

    def send_telemetry(self, steering_angle_deg: float, throttle: float, speed_mph: float, jpeg: bytes,
                       mark: str = ".", sim_time_s: float | None = None) -> None:
        """One telemetry as the simulator sends it: degrees, accelerator, mph, base64 JPEG (and,
        given `sim_time_s`, the simulated clock the simulator does not send: bidil-drive --sim-clock)."""
        if time.monotonic() - self._last_ping > self.ping_every_s:
            self.ping()
        b64 = base64.b64encode(jpeg).decode("ascii")
        self.send_text(protocol.telemetry_message(steering_angle_deg, throttle, speed_mph, b64, mark, sim_time_s))

    def send_manual(self, empty_object: bool = False) -> None:
        """``42["telemetry",null]`` (the simulator in manual mode), or ``{}`` as other clients send."""
        self.send_text(protocol.encode_event("telemetry", {} if empty_object else None))

    def _recv_text(self) -> str:
        assert self.ws is not None
        try:
            opcode, data = self.ws.recv_data()
        except websocket.WebSocketTimeoutException:
            raise ProtocolError(f"no message from the server within {self.timeout_s} s") from None
        except (OSError, websocket.WebSocketException) as e:
            raise ProtocolError(f"connection lost: {e}") from None
        if opcode == ABNF.OPCODE_CLOSE:
            raise ProtocolError("the server closed the connection")
        if opcode != ABNF.OPCODE_TEXT:
            raise ProtocolError(f"expected a text frame, got opcode {opcode}")
        return data.decode("utf-8")

    def recv_reply(self) -> tuple[str, dict]:
        """The next ``steer`` or ``manual`` event, answering pings on the way.

        A steer must carry string steering_angle and throttle (the simulator's parser throws on
        anything else and its loop dies): anything else is a ProtocolError.
        """
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            text = self._recv_text()
            try:
                kind, payload = protocol.decode_server_message(text)
            except ValueError as e:
                raise ProtocolError(str(e)) from None
            if kind == "ping":
                self.send_text(protocol.EIO_PONG)
            elif kind == "pong":
                self.pongs += 1
            elif kind == "steer":
                if not isinstance(payload, dict) or not all(
                        isinstance(payload.get(k), str) for k in ("steering_angle", "throttle")):
                    raise ProtocolError(f"steer values must be JSON strings, got {text[:80]!r}")
                return kind, payload
            elif kind == "manual":
                return kind, payload
            elif kind == "close":
                raise ProtocolError("the server sent an Engine.IO close")
        raise ProtocolError(f"no reply within {self.timeout_s} s")

    def close(self) -> None:
        if self.ws is not None:
            try:
                self.ws.close()
            except (OSError, websocket.WebSocketException):
                pass
            self.ws = None

    def __enter__(self) -> "SimulatorClient":
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.close()
