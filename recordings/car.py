"""The headless simulator's car: a kinematic bicycle model at a fixed physics step."""

from __future__ import annotations

import math
from dataclasses import dataclass

MPH = 0.44704               # m/s per mph
STEER_LIMIT_DEG = 25.0      # as the Udacity simulator
TOP_SPEED_MPH = 30.0
WHEELBASE_M = 2.6
PHYSICS_DT_S = 1.0 / 60.0
MAX_ACCEL = 4.0             # m/s^2 at full throttle
MAX_BRAKE = 8.0             # m/s^2 at full brake (negative throttle or brake)
DRAG = 0.05                 # 1/s: speed lost per second without throttle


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
        throttle = max(-1.0, min(1.0, throttle))
        steps = max(1, round(dt / PHYSICS_DT_S))
        h = dt / steps
        for _ in range(steps):
            self.delta = target
            accel = MAX_ACCEL * throttle if throttle > 0 else MAX_BRAKE * throttle
            accel -= MAX_BRAKE * brake + DRAG * self.v
            self.v = min(max(0.0, self.v + accel * h), TOP_SPEED_MPH * MPH)
            self.x += self.v * math.cos(self.yaw) * h
            self.y += self.v * math.sin(self.yaw) * h
            self.yaw += self.v / WHEELBASE_M * math.tan(self.delta) * h
