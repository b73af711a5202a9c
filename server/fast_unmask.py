"""eventlet's WebSocket server unmasks client frames one byte at a time in Python: about 3 ms
for one 20 KB telemetry, more than the model itself. This replaces that one function with the
same XOR done by numpy. Applied once, on import of server.app; the result is byte-identical
(tests/test_fast_unmask.py checks it against eventlet's own)."""

from __future__ import annotations

import numpy as np
from eventlet.websocket import RFC6455WebSocket

_original = RFC6455WebSocket.__dict__["_apply_mask"]


def apply_mask(data, mask, length=None, offset=0) -> bytes:
    """XOR `length` bytes of `data` with the 4-byte `mask`, starting at mask position `offset`."""
    if length is None:
        length = len(data)
    if length == 0:
        return b""
    key = np.roll(np.frombuffer(bytes(mask), dtype=np.uint8), -(offset % 4))
    return (np.frombuffer(data, dtype=np.uint8, count=length) ^ np.resize(key, length)).tobytes()


def install() -> None:
    RFC6455WebSocket._apply_mask = staticmethod(apply_mask)


def eventlet_apply_mask(data, mask, length=None, offset=0) -> bytes:
    """eventlet's own implementation, kept for the equivalence test."""
    return _original.__func__(data, mask, length, offset)
