"""The path a recording drove: each row's recorded speed and steering, through the bicycle
model of the simulator's car (wheelbase 2.6 m, 25 degrees at full steering), give the distance
driven to the next row (m) and the path's curvature over it (1/m, + left). Integrated, they give
the path in the plane (x, y in m, heading in rad), one piece per gap-free segment
(recordings.logs.segments). The recorded world drives along it; training labels views with the
steering that returns to it (models.recovery).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from recordings.logs.segments import gap_threshold_s

MPH = 0.44704               # m/s per mph
STEER_LIMIT_DEG = 25.0      # as the Udacity simulator
WHEELBASE_M = 2.6
DEFAULT_DT_S = 1.0 / 15.0   # a row period where the log has no timestamps


def curvature(steering):
    """Path curvature (1/m, + left) of the bicycle at normalised `steering` (+ right, clipped);
    a float or an array."""
    return np.tan(-np.clip(steering, -1.0, 1.0) * math.radians(STEER_LIMIT_DEG)) / WHEELBASE_M


def steering_for(curvature_per_m):
    """The normalised steering (+ right) that drives a path of this curvature (1/m, + left)."""
    return -np.degrees(np.arctan(np.asarray(curvature_per_m) * WHEELBASE_M)) / STEER_LIMIT_DEG


def pursuit_curvature(target: tuple[float, float], offset_m: float = 0.0, heading_rad: float = 0.0,
                      forward_m: float = 0.0) -> float:
    """Pure pursuit: the curvature (1/m, + left) of the arc from a pose forward_m ahead of the
    origin and offset_m left of it, turned heading_rad left, through `target` (forward, left m)."""
    dx, dy = target[0] - forward_m, target[1] - offset_m
    lateral = -dx * math.sin(heading_rad) + dy * math.cos(heading_rad)
    return 2.0 * lateral / max(dx * dx + dy * dy, 1e-6)


@dataclass
class RecordedPath:
    """The recorded drive as a path, one entry per row: distance along its segment s (m), the
    plane pose x, y (m), heading (rad), the curvature until the next row (1/m, + left), the
    recorded speed (m/s), and the segments as [lo, hi) row ranges."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    segments: list[tuple[int, int]]
    t: np.ndarray

    def segment_of(self, i: int) -> tuple[int, int]:
        return next(seg for seg in self.segments if seg[0] <= i < seg[1])

    def row_at(self, lo: int, hi: int, s: float) -> int:
        """The last row of segment [lo, hi) at or behind distance s."""
        return lo + max(0, int(np.searchsorted(self.s[lo:hi], s, side="right")) - 1)


def row_times(frames) -> np.ndarray:
    """The rows' times (s): their timestamps, or DEFAULT_DT_S apart where any is missing."""
    t = np.array([f.timestamp_s if f.timestamp_s is not None else np.nan for f in frames], float)
    return np.arange(len(frames)) * DEFAULT_DT_S if np.isnan(t).any() else t


def frame_rate(t: np.ndarray) -> float:
    """The median frame rate (frames per s) of rows with times `t` (s), over the gaps between
    rows that moved on in time; 1 / DEFAULT_DT_S where there are none."""
    d = np.diff(np.asarray(t, float))
    d = d[d > 0]
    return 1.0 / float(np.median(d)) if len(d) else 1.0 / DEFAULT_DT_S


def recorded_path(frames) -> RecordedPath:
    """The path of `frames` (rows of a DrivingLog), from their times, speeds and steering."""
    return path_of(row_times(frames), np.array([f.speed_mph for f in frames], float),
                   np.array([f.steering for f in frames], float))


def path_of(t: np.ndarray, speed_mph: np.ndarray, steering: np.ndarray) -> RecordedPath:
    """The path of rows with times `t` (s), speeds (mph) and normalised steering (+ right)."""
    n = len(t)
    t = np.asarray(t, float)
    v = np.asarray(speed_mph, float) * MPH
    k = curvature(np.asarray(steering, float))
    gap = gap_threshold_s(t) if n > 2 else 1.0
    dt = np.diff(t)
    cuts = [0] + [i + 1 for i in range(n - 1) if not 0 <= dt[i] <= gap] + [n]
    s, x, y, h = (np.zeros(n) for _ in range(4))
    for lo, hi in zip(cuts, cuts[1:]):
        for i in range(lo, hi - 1):
            ds = 0.5 * (v[i] + v[i + 1]) * dt[i]
            s[i + 1] = s[i] + ds
            h[i + 1] = h[i] + k[i] * ds
            mid = h[i] + 0.5 * k[i] * ds
            x[i + 1], y[i + 1] = x[i] + ds * math.cos(mid), y[i] + ds * math.sin(mid)
    return RecordedPath(s, x, y, h, k, v, [(a, b) for a, b in zip(cuts, cuts[1:]) if b > a], t)
