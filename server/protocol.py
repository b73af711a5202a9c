"""The Udacity simulator's wire protocol, as the simulator really speaks it.

One module for both sides: the drive server decodes telemetry and encodes replies with it, and
the mock simulator (recordings.replay) builds the simulator's exact bytes with it. See
``../shared/docs/udacity-sim-protocol.md`` for the facts this follows:

- a direct WebSocket to ``/socket.io/?EIO=4&transport=websocket``, text frames, every message
  over 1016 bytes split into continuation frames;
- the client never sends the Socket.IO connect ``40``, and pings (``2``) from its side;
- ``42["telemetry",{...}]`` with every value a JSON STRING formatted by C# ``ToString("N4")`` in
  the machine's locale (``"0,0000"`` on a comma-decimal locale), ``null`` or ``{}`` while driving
  manually; replies ``42["steer",{"steering_angle":"<float>","throttle":"<float>"}]`` with
  string values, or ``42["manual",{}]``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

PATH = "/socket.io/"
QUERY = "EIO=4&transport=websocket"
FRAGMENT_BYTES = 1016          # the simulator's WebSocket library splits messages at this size
STEERING_LIMIT_DEG = 25.0      # the simulator multiplies normalised steering by this
MAX_IMAGE_CHARS = 2_000_000    # a telemetry image (base64) longer than this is refused undecoded

# Engine.IO packet types (text) and the Socket.IO event prefix
EIO_OPEN, EIO_CLOSE, EIO_PING, EIO_PONG, EIO_MESSAGE = "0", "1", "2", "3", "4"
SIO_CONNECT, SIO_EVENT = "40", "42"


class TelemetryError(ValueError):
    """A telemetry message that cannot drive the model; the message says which field and why."""


@dataclass(frozen=True)
class Telemetry:
    """One telemetry message. Units: degrees, accelerator 0..1, mph; image is base64 JPEG text."""

    steering_angle_deg: float
    throttle: float
    speed_mph: float
    image_b64: str
    decimal_mark: str = "."
    sim_time_s: float | None = None  # "sim_time": sent by bidil-replay for bidil-drive --sim-clock, never by the simulator


def parse_number(text: str) -> tuple[float, str]:
    """A C# ``N4`` number in any locale -> (value, decimal mark ``.`` or ``,``).

    ``"-3.1250"`` -> (-3.125, "."), ``"30,1900"`` -> (30.19, ","), ``"1,234.5000"`` -> (1234.5, ".").
    The decimal mark is the LAST of ``.`` or ``,``; the other one, if present, groups thousands.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):  # lenient: modern clients
        if not math.isfinite(text):
            raise TelemetryError(f"not a finite number: {text}")
        return float(text), "."
    if not isinstance(text, str):
        raise TelemetryError(f"expected a number as a string, got {type(text).__name__}")
    s = text.strip().replace("\u00a0", "").replace(" ", "")
    mark = "," if s.rfind(",") > s.rfind(".") else "."
    group = "." if mark == "," else ","
    if s.count(mark) > 1:
        raise TelemetryError(f"not a number: {text[:40]!r}")
    try:
        value = float(s.replace(group, "").replace(mark, "."))
    except ValueError:
        raise TelemetryError(f"not a number: {text[:40]!r}") from None
    if not math.isfinite(value):
        raise TelemetryError(f"not a finite number: {text[:40]!r}")
    return value, mark


def format_number(value: float, mark: str = ".") -> str:
    """A float as the simulator's ``float.Parse`` reads it in the client's locale."""
    s = f"{value:.6f}"
    return s.replace(".", ",") if mark == "," else s


def decode_telemetry(data) -> Telemetry | None:
    """The payload of a ``telemetry`` event -> Telemetry, or None for manual mode (null or {}).

    Raises TelemetryError naming the bad field: missing, not a string, not a number, oversized.
    """
    if data is None or data == {}:
        return None
    if not isinstance(data, dict):
        raise TelemetryError(f"telemetry must be an object, got {type(data).__name__}")
    image = data.get("image")
    if not isinstance(image, str):
        raise TelemetryError("field 'image' missing or not a string")
    if len(image) > MAX_IMAGE_CHARS:
        raise TelemetryError(f"field 'image' is {len(image)} characters, over the {MAX_IMAGE_CHARS} limit")
    values, marks = {}, set()
    for key in ("steering_angle", "throttle", "speed"):
        if key not in data:
            raise TelemetryError(f"field {key!r} missing")
        try:
            values[key], mark = parse_number(data[key])
        except TelemetryError as e:
            raise TelemetryError(f"field {key!r}: {e}") from None
        if "," in str(data[key]) or "." in str(data[key]):
            marks.add(mark)
    sim_time = None
    if "sim_time" in data:
        try:
            sim_time, _ = parse_number(data["sim_time"])
        except TelemetryError as e:
            raise TelemetryError(f"field 'sim_time': {e}") from None
    return Telemetry(values["steering_angle"], values["throttle"], values["speed"], image,
                     "," if marks == {","} else ".", sim_time)


def steer_payload(steering: float, throttle: float, mark: str = ".") -> dict:
    """The ``steer`` event's payload: normalised steering [-1, 1] and throttle, as strings."""
    return {"steering_angle": format_number(steering, mark), "throttle": format_number(throttle, mark)}


def encode_event(name: str, payload) -> str:
    """A Socket.IO event on the default namespace as text: ``42["name",payload]``."""
    return SIO_EVENT + json.dumps([name, payload], separators=(",", ":"))


def telemetry_message(steering_angle_deg: float, throttle: float, speed_mph: float, image_b64: str,
                      mark: str = ".", sim_time_s: float | None = None) -> str:
    """The simulator's exact telemetry text, with ``N4`` strings in the given decimal mark.
    `sim_time_s` adds a "sim_time" field (seconds, 6 decimals), which the simulator never sends:
    the mock simulator's simulated clock, for bidil-drive --sim-clock."""
    def n4(x: float) -> str:
        s = f"{x:,.4f}"  # N4 groups thousands
        return s.translate(str.maketrans({",": ".", ".": ","})) if mark == "," else s

    fields = {"steering_angle": n4(steering_angle_deg), "throttle": n4(throttle), "speed": n4(speed_mph),
              "image": image_b64}
    if sim_time_s is not None:
        fields["sim_time"] = f"{sim_time_s:.6f}"
    return encode_event("telemetry", fields)


def decode_server_message(text: str) -> tuple[str, object]:
    """A server's text message -> (kind, payload), kind one of open, ping, pong, connect, event
    name (steer, manual, ...), close or other. Raises ValueError on a malformed event."""
    if text.startswith(SIO_EVENT):
        event = json.loads(text[2:])
        if not isinstance(event, list) or not event or not isinstance(event[0], str):
            raise ValueError(f"malformed event {text[:60]!r}")
        return event[0], (event[1] if len(event) > 1 else None)
    if text.startswith(SIO_CONNECT):
        return "connect", text[2:]
    kinds = {EIO_OPEN: "open", EIO_PING: "ping", EIO_PONG: "pong", EIO_CLOSE: "close"}
    return kinds.get(text[:1], "other"), text[1:]
