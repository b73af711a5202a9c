"""Recovery by view synthesis, after NVIDIA's PilotNet training (Bojarski et al. 2016): training
views from where the car was not, labelled with the steering that brings it back.

A sample's virtual car stands a random lateral offset (up to +-OFFSET_M, + left) and heading
error (up to +-HEADING_DEG, + left) away from the recorded pose of its row. Its view is warped
from the nearest of the row's three cameras with the calibrated camera geometry
(recordings.logs.camera), the pixels that camera cannot see filled as the recorded world fills
them. Its label is the recorded steering plus the pure-pursuit correction towards the recorded
path (recordings.logs.path) RETURN_S seconds ahead at the recorded speed, or at the speed the
car will be driven at where one is given (at least MIN_LOOKAHEAD_M): the curvature that reaches
the path's point from the displaced pose, less the curvature that reaches it from the recorded
pose. At zero deviation the label is the recorded one
exactly; it replaces the side cameras' fixed +-0.2 and the pixel shift's 0.002 per px, which
have no geometry behind them.
"""

from __future__ import annotations

import math

import numpy as np

from recordings.logs.camera import UDACITY_CAMERA, CameraGeometry, fill_unseen, rgba, warp_ground_box, warp_rgba
from recordings.logs.path import MPH, RecordedPath, pursuit_curvature, steering_for

OFFSET_M = 1.5
HEADING_DEG = 10.0
RETURN_S = 2.0
MIN_LOOKAHEAD_M = 6.0
MAX_HEADING_DEG = 30.0  # as recordings.worlds.recorded.world, which intervenes past it (worlds may not import training)


def check_ranges(return_mph: float, heading_deg: float) -> None:
    """ValueError unless return_mph (the labels' return speed, mph; 0: recorded) is >= 0 and
    heading_deg (the views' heading range, +- degrees) is within the recorded world's limit."""
    if not return_mph >= 0:
        raise ValueError("--recovery-mph must be >= 0 (mph)")
    if not 0 < heading_deg <= MAX_HEADING_DEG:
        raise ValueError(f"--recovery-heading-deg must be in (0, {MAX_HEADING_DEG:g}] degrees (the recorded world's limit)")


def draw_deviation(rng: np.random.Generator, heading_deg: float = HEADING_DEG) -> tuple[float, float]:
    """A random (lateral offset m, heading error rad), uniform over +-OFFSET_M and +-heading_deg."""
    return float(rng.uniform(-OFFSET_M, OFFSET_M)), math.radians(float(rng.uniform(-heading_deg, heading_deg)))


def path_point(path: RecordedPath, i: int, ahead_m: float) -> tuple[float, float]:
    """The recorded path's point `ahead_m` along it from row i, in row i's frame (forward m,
    left m); past its segment's end, straight on from the last row."""
    lo, hi = path.segment_of(i)
    target = path.s[i] + ahead_m
    if target <= path.s[hi - 1]:
        x, y = np.interp(target, path.s[lo:hi], path.x[lo:hi]), np.interp(target, path.s[lo:hi], path.y[lo:hi])
    else:
        rest = target - path.s[hi - 1]
        x = path.x[hi - 1] + rest * math.cos(path.heading[hi - 1])
        y = path.y[hi - 1] + rest * math.sin(path.heading[hi - 1])
    c, s = math.cos(path.heading[i]), math.sin(path.heading[i])
    dx, dy = x - path.x[i], y - path.y[i]
    return c * dx + s * dy, -s * dx + c * dy


def return_steering(path: RecordedPath, steering: float, i: int, offset_m: float, heading_rad: float,
                    return_s: float = RETURN_S, forward_m: float = 0.0, return_mph: float | None = None) -> float:
    """The normalised steering (+ right) that brings a car offset_m left of row i's recorded
    pose (and forward_m ahead of it, along the row's heading), turned heading_rad left, back to
    the recorded path (`steering`: the row's label) within return_s seconds at return_mph (mph;
    None or 0: the row's recorded speed)."""
    if offset_m == 0.0 and heading_rad == 0.0 and forward_m == 0.0:
        return float(steering)
    speed = return_mph * MPH if return_mph else float(path.speed[i])  # m/s
    target = path_point(path, i, forward_m + max(MIN_LOOKAHEAD_M, speed * return_s))
    correction = (steering_for(pursuit_curvature(target, offset_m, heading_rad, forward_m))
                  - steering_for(pursuit_curvature(target, forward_m=forward_m)))
    return float(np.clip(steering + correction, -1.0, 1.0))


def nearest_camera(cameras, offset_m: float, geometry: CameraGeometry = UDACITY_CAMERA) -> tuple[str, float]:
    """(name, lateral position m) of the camera in `cameras` nearest a car offset_m to the left."""
    at = {"center": 0.0, "left": geometry.side_offset_m, "right": -geometry.side_offset_m}
    name = min((c for c in cameras if c in at), key=lambda c: abs(offset_m - at[c]))
    return name, at[name]


def synthesised_view(frame: np.ndarray, offset_m: float, heading_rad: float, rows: tuple[int, int] | None = None,
                     geometry: CameraGeometry = UDACITY_CAMERA, sky: bool = False) -> np.ndarray:
    """The RGB view from a camera offset_m left of the one that took `frame`, turned heading_rad
    left. rows: the band of rows `frame` holds and the view needs (the training cache's; the rest
    is unknown, and comes back black). Below the horizon the ground warp alone is exact; above
    it, with rows=None or sky=True (a crop from above the horizon reads those rows), everything
    is taken as infinitely far away, as the recorded world takes it."""
    if offset_m == 0.0 and heading_rad == 0.0:
        return frame
    if rows is None:
        return fill_unseen(warp_rgba(rgba(frame, geometry), geometry, offset_m, heading_rad))
    lo, hi = rows
    out = warp_ground_box(rgba(np.ascontiguousarray(frame[lo:hi]), geometry, lo), geometry, (lo, hi, 0, frame.shape[1]),
                          offset_m, heading_rad, source_row0=lo, sky=sky)
    view = np.zeros_like(frame)
    view[lo:hi] = fill_unseen(out)
    return view
