"""The recorded path's driver: DAgger's expert, and driven itself, the recorded world's ceiling.

It knows where the car is (no camera) and steers back to the recorded path from there: the
human's steering at the nearest row, smoothed over ``smooth_s`` seconds, plus the pure-pursuit
correction from the car's offset and heading (models.recovery.return_steering, the label of the
recovery augmentation). Its speed comes from the server's PI controller at the set speed (or the
recording's, in the recorded speed mode).

Two settings of it:
- **DAgger's labeller** smooths as the model it labels for was trained (its provenance's
  ``smooth_s``: 0.5 s in the default recipe since 2026-12-24; ``SMOOTH_S``, 1.5 s, where a model
  does not say): driven, it scores what a model that learned those labels would.
- **The world's ceiling** (``smooth_s=0``; bidil-replay --expert, ceiling.py) steers with the
  human's own steering: it follows the human's line, within a metre, at any speed. A world that
  charges it charges a car that drives where the human drove, so each of its interventions is
  the world's, not a model's. (Smoothed over 1.5 s, a keyboard driver's one-frame full locks on
  a hairpin become half locks: the labeller falls 1 to 3 m behind the path there and passes the
  world's 30-degree heading limit, on the real jungle recordings.)
"""

from __future__ import annotations

import numpy as np

from recordings.logs.path import MPH

SMOOTH_S = 1.5     # seconds: the human's steering smoothed where a model's provenance holds no smooth_s (older models)


def nearest_row(path, lo: int, hi: int, s: float) -> int:
    """The row of segment [lo, hi) nearest distance s (m) along the path."""
    i = path.row_at(lo, hi, s)
    return i + 1 if i + 1 < hi and abs(path.s[i + 1] - s) < abs(s - path.s[i]) else i


def smoothed_steering(frames, seconds: float = SMOOTH_S) -> np.ndarray:
    """The rows' steering (normalised, + right) averaged over a centred `seconds` window within
    each gap-free segment, as bidil-train smooths its labels (models.dataset.smooth_steering)."""
    from models.dataset import smooth_steering

    t = np.array([f.timestamp_s if f.timestamp_s is not None else i * 0.1 for i, f in enumerate(frames)])
    return smooth_steering(np.array([f.steering for f in frames], np.float32), t, seconds).astype(float)


LINES = ("path", "centre")


class PathExpert:
    """The steering (normalised, + right) that brings `world`'s car (a RecordedWorld) back to
    its recorded path from where it is now, aiming return_s seconds ahead (None: the recovery
    labels' models.recovery.RETURN_S) at return_mph (None: the recorded speed, as those labels by
    default), from the human's steering smoothed over smooth_s seconds (0: as recorded).
    line "centre": back to the world's centre line instead (RecordedWorld.centre_at, taken as
    parallel to the path where the car is): the line a driver who keeps the road's middle drives."""

    def __init__(self, world, return_s: float | None = None, return_mph: float | None = None,
                 smooth_s: float = SMOOTH_S, line: str = "path") -> None:
        if line not in LINES:
            raise ValueError(f"line must be one of {LINES}, got {line!r}")
        self.world, self.line = world, line
        self.base = (smoothed_steering(world.todo, smooth_s) if smooth_s > 0
                     else np.array([f.steering for f in world.todo], float))
        self.return_s, self.return_mph = return_s, return_mph

    def steering(self) -> float:
        from models.recovery import return_steering

        w = self.world
        lo, hi = w.path.segments[w.segment]
        j = nearest_row(w.path, lo, hi, w.s)
        ahead = {} if self.return_s is None else {"return_s": self.return_s}
        offset = w.offset_m + (w.centre_at(w.s) if self.line == "centre" else 0.0)  # m, + left of the line aimed at
        return return_steering(w.path, float(self.base[j]), j, offset, w.heading_rad,
                               forward_m=w.s - float(w.path.s[j]), return_mph=self.return_mph, **ahead)


def expert_drive(world, set_speed_mph: float | None = None, return_s: float | None = None,
                 return_mph: float | None = None, smooth_s: float = SMOOTH_S, line: str = "path"):
    """Drive `world` with the PathExpert (no frames are rendered) at `set_speed_mph` (default:
    bidil-drive's) through the server's PIController; returns the world, with its rows.
    smooth_s: the labeller's 1.5 s (default), or 0 for the world's ceiling (the human's line);
    line: the PathExpert's (the recorded path, or the world's centre line)."""
    from server.controller import PIController

    expert = PathExpert(world, return_s, return_mph, smooth_s, line)
    speed = PIController() if set_speed_mph is None else PIController(set_speed_mph)
    while not world.done():
        steering = expert.steering()
        world.locate()
        world.advance(steering, speed.update(world.v / MPH, steering))
    return world
