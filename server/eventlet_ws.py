"""Two changes to eventlet's WebSocket server, applied once on import of server.app.

1. Unmasking. eventlet unmasks client frames one byte at a time in Python: about 3 ms for one
   20 KB telemetry, more than the model itself. ``apply_mask`` does the same XOR with numpy,
   byte for byte identical (tests/test_eventlet_ws.py checks it against eventlet's own).
2. Invalid UTF-8. eventlet fails the whole connection (close 1007) on a text frame that is not
   valid UTF-8. The simulator's loop stops for good on an unanswered telemetry, so here such
   bytes decode to U+FFFD instead: the message then fails validation like any other bad
   telemetry and is answered with a safe control, and the connection lives on.
"""

from __future__ import annotations

import codecs

import numpy as np
from eventlet.websocket import RFC6455WebSocket

_original_apply_mask = RFC6455WebSocket.__dict__["_apply_mask"]


def apply_mask(data, mask, length=None, offset=0) -> bytes:
    """XOR `length` bytes of `data` with the 4-byte `mask`, starting at mask position `offset`."""
    if length is None:
        length = len(data)
    if length == 0:
        return b""
    key = np.roll(np.frombuffer(bytes(mask), dtype=np.uint8), -(offset % 4))
    return (np.frombuffer(data, dtype=np.uint8, count=length) ^ np.resize(key, length)).tobytes()


def eventlet_apply_mask(data, mask, length=None, offset=0) -> bytes:
    """eventlet's own implementation, kept for the equivalence test."""
    return _original_apply_mask.__func__(data, mask, length, offset)


class LenientUtf8Decoder:
    """eventlet's incremental text decoder, with invalid bytes replaced instead of fatal."""

    def __init__(self) -> None:
        self.decoder = codecs.getincrementaldecoder("utf8")(errors="replace")

    def reset(self) -> None:
        self.decoder.reset()

    def decode(self, data, final=False):
        return self.decoder.decode(data, final)


def install() -> None:
    RFC6455WebSocket._apply_mask = staticmethod(apply_mask)
    RFC6455WebSocket.UTF8Decoder = LenientUtf8Decoder
