"""PIController: throttle from the speed error, one update per telemetry frame.

Like the classic drive.py (Kp 0.1, Ki 0.002, integral summed once per frame), plus what it
lacks: the integral stops growing while the output is saturated in the error's direction
(conditional-integration anti-windup), the integral itself is bounded, the throttle is
clamped to [-1, 1], and the set speed can drop with |steering| so the car slows in curves.
"""

from __future__ import annotations

import math


class PIController:
    """Speed controller. Speeds in mph; steering normalised [-1, 1]; throttle in [-1, 1]."""

    def __init__(self, set_speed_mph: float = 9.0, kp: float = 0.1, ki: float = 0.002,
                 slowdown: float = 0.0, throttle_limits: tuple[float, float] = (-1.0, 1.0),
                 integral_limit_mph_frames: float = 500.0) -> None:
        if not 0.0 <= slowdown <= 1.0:
            raise ValueError(f"slowdown must be in [0, 1], got {slowdown}")
        if set_speed_mph < 0:
            raise ValueError(f"set speed must be >= 0 mph, got {set_speed_mph}")
        self.set_speed_mph = set_speed_mph
        self.kp, self.ki = kp, ki
        self.slowdown = slowdown
        self.low, self.high = throttle_limits
        self.integral_limit = integral_limit_mph_frames
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def target_mph(self, steering: float = 0.0) -> float:
        """The set speed, lowered by ``slowdown * |steering|`` (steering clipped to [-1, 1])."""
        return self.set_speed_mph * (1.0 - self.slowdown * min(abs(steering), 1.0))

    def update(self, speed_mph: float, steering: float = 0.0) -> float:
        """One frame: measured speed (mph) -> throttle in [low, high]."""
        if not math.isfinite(speed_mph):
            return 0.0
        error = self.target_mph(steering if math.isfinite(steering) else 0.0) - speed_mph
        unclamped = self.kp * error + self.ki * (self.integral + error)
        saturated = (unclamped > self.high and error > 0) or (unclamped < self.low and error < 0)
        if not saturated:
            self.integral = max(-self.integral_limit, min(self.integral_limit, self.integral + error))
        throttle = self.kp * error + self.ki * self.integral
        return max(self.low, min(self.high, throttle))
