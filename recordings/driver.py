"""The closed-loop driver: one loop that drives any world through a controller.

A world (``recordings.worlds.synthetic.world.TrackWorld``: bidil-sim's tracks;
``recordings.worlds.recorded.world.RecordedWorld``: a recording warped to where the car would be)
offers ``observe() -> Observation``, ``advance(steering, throttle)``, ``done()`` and
``sim_time_s``. A controller maps an Observation to (normalised steering, throttle):
``server_control`` asks a drive server with the simulator's exact bytes, so bidil-sim and
bidil-replay --closed-loop both measure what the real simulator would get.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import cv2
import numpy as np


def encode_jpeg(rgb: np.ndarray) -> bytes:
    """JPEG at quality 75, the default of the Unity encoder the simulator uses."""
    return cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 75])[1].tobytes()


@dataclass
class Observation:
    """What the simulator would send: the centre camera JPEG and the car's telemetry (degrees,
    throttle, mph); `info` carries what a world knows besides (for experts and tests)."""

    jpeg: bytes
    steering_deg: float
    throttle: float
    speed_mph: float
    info: dict[str, Any] = field(default_factory=dict)
    sim_time_s: float | None = None  # the simulated clock, sent only to a bidil-drive --sim-clock


class World(Protocol):
    sim_time_s: float

    def observe(self) -> Observation: ...

    def advance(self, steering: float, throttle: float) -> None: ...

    def done(self) -> bool: ...


Control = Callable[[Observation], tuple[float, float]]


def drive(world: World, control: Control, realtime: bool = False, progress=None) -> World:
    """Observe, ask the controller, advance, until the world is done. realtime: pace the loop at
    the world's simulated time instead of as fast as the controller answers."""
    t_wall = time.monotonic()
    while not world.done():
        observation = world.observe()
        steering, throttle = control(observation)
        world.advance(steering, throttle)
        if progress is not None:
            progress.update()
        if realtime:
            time.sleep(max(0.0, t_wall + world.sim_time_s - time.monotonic()))
    return world


def server_control(client, strict: bool = False) -> Control:
    """A controller that sends each observation as telemetry to a drive server (a connected
    recordings.sim_client.SimulatorClient) and returns its steer. A manual reply gives (0, 0),
    or with `strict` a ProtocolError, as does an unparsable steer."""
    from recordings.sim_client import ProtocolError
    from server import protocol

    def control(obs: Observation) -> tuple[float, float]:
        client.send_telemetry(obs.steering_deg, obs.throttle, obs.speed_mph, obs.jpeg, sim_time_s=obs.sim_time_s)
        kind, payload = client.recv_reply()
        if kind != "steer":
            if strict:
                raise ProtocolError(f"frame {obs.info.get('frame')}: expected steer, got {kind}")
            return 0.0, 0.0
        try:
            return (protocol.parse_number(payload["steering_angle"])[0], protocol.parse_number(payload["throttle"])[0])
        except protocol.TelemetryError as e:
            raise ProtocolError(f"frame {obs.info.get('frame')}: unparsable steer {payload}: {e}") from None

    return control
