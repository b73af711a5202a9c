"""The car both worlds drive: a kinematic bicycle model at a fixed physics step, with the
simulator's steering limit, throttle, brake and top speed. bidil-sim moves it over its tracks;
the recorded world uses its speed law (`accelerate`) and its steering geometry along a recorded path."""

from __future__ import annotations

import math
from dataclasses import dataclass

from recordings.logs.path import MPH, STEER_LIMIT_DEG, WHEELBASE_M

TOP_SPEED_MPH = 30.0
PHYSICS_DT_S = 1.0 / 60.0
MAX_ACCEL = 4.0             # m/s^2 at full throttle
MAX_BRAKE = 8.0             # m/s^2 at full brake (negative throttle or brake)
DRAG = 0.05                 # 1/s: speed lost per second without throttle


def accelerate(v: float, throttle: float, h: float, brake: float = 0.0) -> float:
    """The speed (m/s) after `h` seconds at `throttle` in [-1, 1] (negative brakes) and `brake`
    0..1, from speed `v` (m/s): full throttle 4 m/s^2, full brake 8 m/s^2, drag 0.05 per s,
    between 0 and the 30 mph top speed."""
    throttle = max(-1.0, min(1.0, throttle))
    a = MAX_ACCEL * throttle if throttle > 0 else MAX_BRAKE * throttle
    a -= MAX_BRAKE * brake + DRAG * v
    return min(max(0.0, v + a * h), TOP_SPEED_MPH * MPH)


@dataclass
class Car:
    """Position x, y (m), heading yaw (rad), speed v (m/s), steering angle delta (rad)."""

    x: float
    y: float
    yaw: float
    v: float = 0.0
    delta: float = 0.0

    @property
    def speed_mph(self) -> float:
        return self.v / MPH

    @property
    def steering_deg(self) -> float:
        return math.degrees(self.delta)

    def step(self, steering: float, throttle: float, dt: float, brake: float = 0.0) -> None:
        """Advance `dt` seconds in fixed physics steps. steering normalised [-1, 1] (positive
        right, as the simulator), throttle [-1, 1] (negative brakes), brake 0..1."""
        target = -max(-1.0, min(1.0, steering)) * math.radians(STEER_LIMIT_DEG)  # right is -yaw
        steps = max(1, round(dt / PHYSICS_DT_S))
        h = dt / steps
        for _ in range(steps):
            self.delta = target
            self.v = accelerate(self.v, throttle, h, brake)
            self.x += self.v * math.cos(self.yaw) * h
            self.y += self.v * math.sin(self.yaw) * h
            self.yaw += self.v / WHEELBASE_M * math.tan(self.delta) * h
