"""A python-socketio 5 server that also admits the Udacity simulator's old-dialect client.

Current python-socketio drops every event of a client that never sent the Socket.IO connect
packet ``40`` ("not connected to namespace /"), and python-engineio 4 ignores pings sent by a
client. The simulator does both: it speaks Engine.IO 3 / Socket.IO 2 behind an ``EIO=4`` URL.
This server, on current releases and with no option changed for modern clients:

- answers a client's Engine.IO ping ``2`` with a pong ``3`` (only old-protocol clients send it),
  and takes that ping as the sign of an old client: it connects it to ``/`` at once, so the
  connect handler runs (and can send its first ``steer``) right after the socket opens;
- connects a client to the event's namespace before handling an event that arrives without a
  ``40`` (old clients that do not ping first);
- hands an event message over ``max_event_chars``, or one that fails to parse, to
  ``on_bad_event(sid, reason)`` instead of parsing it or dropping it, so the app can still
  answer it (the simulator's loop stops for good on an unanswered telemetry).

Modern clients (python-socketio 5, socket.io 4 in a browser) send ``40`` first and pass
through untouched. Sending ``40{sid}`` to the simulator is harmless: it ignores it.
"""

from __future__ import annotations

import logging
from typing import Callable

import engineio
import socketio
from engineio import packet as eio_packet
from engineio.socket import Socket as EioSocket

log = logging.getLogger(__name__)


class _OldClientAwareSocket(EioSocket):
    """An Engine.IO socket that answers client pings, as Engine.IO 3 servers did."""

    def receive(self, pkt):
        if pkt.packet_type == eio_packet.PING:
            self.send(eio_packet.Packet(eio_packet.PONG, pkt.data))
            self.server.on_client_ping(self.sid)
            return
        super().receive(pkt)


class _EngineIoServer(engineio.Server):
    on_client_ping: Callable[[str], None] = staticmethod(lambda sid: None)

    def _trigger_event(self, event, *args, **kwargs):
        if event == "connect":  # the socket object exists now; give it the old-client behaviour
            sock = self.sockets.get(args[0])
            if sock is not None and type(sock) is EioSocket:
                sock.__class__ = _OldClientAwareSocket
        return super()._trigger_event(event, *args, **kwargs)


class SimulatorCompatibleServer(socketio.Server):
    """socketio.Server that admits the simulator's client; see the module docstring."""

    def __init__(self, *args, max_event_chars: int = 4_000_000,
                 on_bad_event: Callable[[str, str], None] | None = None, **kwargs) -> None:
        # the transport limit sits above ours so an oversized event reaches us and is answered
        kwargs.setdefault("max_http_buffer_size", 4 * max_event_chars)
        super().__init__(*args, **kwargs)
        self.max_event_chars = max_event_chars
        self.on_bad_event = on_bad_event or (lambda sid, reason: None)
        self.eio.on_client_ping = self._admit_old_client

    def _engineio_server_class(self):
        return _EngineIoServer

    def _admit_old_client(self, eio_sid: str, namespace: str = "/") -> str | None:
        """Connect an Engine.IO client to `namespace` as if it had sent ``40``; returns its sid."""
        sid = self.manager.sid_from_eio_sid(eio_sid, namespace)
        if sid is None and eio_sid in self.environ:
            log.debug("%s: old-protocol client, connecting it to %s without 40", eio_sid, namespace)
            self._handle_connect(eio_sid, namespace, None)
            sid = self.manager.sid_from_eio_sid(eio_sid, namespace)
        return sid

    def _handle_eio_message(self, eio_sid, data):
        if isinstance(data, str) and data.startswith("2") and eio_sid not in self._binary_packet:
            namespace = "/"
            if data[1:2] == "/":  # 2/ns,[...]
                namespace = data[1:].split(",", 1)[0]
            sid = self._admit_old_client(eio_sid, namespace)
            if len(data) > self.max_event_chars:
                self.on_bad_event(sid, f"message of {len(data)} characters, over the {self.max_event_chars} limit")
                return
            try:
                pkt = self.packet_class(encoded_packet=data)
            except (ValueError, RecursionError, TypeError) as e:
                self.on_bad_event(sid, f"unparsable event ({type(e).__name__})")
                return
            if not isinstance(pkt.data, list) or not pkt.data or not isinstance(pkt.data[0], str):
                self.on_bad_event(sid, "event without a name")
                return
            self._handle_event(eio_sid, pkt.namespace, pkt.id, pkt.data)
            return
        super()._handle_eio_message(eio_sid, data)
