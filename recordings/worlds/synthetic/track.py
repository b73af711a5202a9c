"""Closed test tracks for the headless simulator: a centre line, a lane width, a look.

A track is data: a closed centre line sampled every 0.5 m (metres, counter-clockwise), its
cumulative arc length, the half width of the road, and the colours of road, markings and ground.
The shapes are radial Fourier curves r(theta) = R + sum a_k cos(k theta + phi_k): smooth,
closed, never self-crossing while sum |a_k| < R.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SPACING_M = 0.5


@dataclass(frozen=True)
class Track:
    name: str
    centre: np.ndarray        # (N, 2) metres
    s: np.ndarray             # (N,) arc length at each point, metres
    length_m: float
    half_width_m: float
    road_rgb: tuple[int, int, int]
    line_rgb: tuple[int, int, int]
    ground_rgb: tuple[int, int, int]

    def heading(self, i: np.ndarray | int) -> np.ndarray:
        """Direction of travel (radians) at centre-line index i."""
        d = self.centre[(np.asarray(i) + 1) % len(self.centre)] - self.centre[np.asarray(i) % len(self.centre)]
        return np.arctan2(d[..., 1], d[..., 0])

    def nearest(self, x: float, y: float, hint: int | None = None, window: int = 80) -> int:
        """Index of the centre-line point nearest (x, y); searches around `hint` when given."""
        n = len(self.centre)
        idx = np.arange(n) if hint is None else (hint + np.arange(-window, window + 1)) % n
        d = np.sum((self.centre[idx] - (x, y)) ** 2, axis=1)
        return int(idx[np.argmin(d)])

    def frame_of(self, x: float, y: float, hint: int | None = None) -> tuple[int, float, float]:
        """(index, arc length s, signed lateral offset: + left of the centre line) of a point."""
        i = self.nearest(x, y, hint)
        h = float(self.heading(i))
        dx, dy = x - self.centre[i, 0], y - self.centre[i, 1]
        along = dx * np.cos(h) + dy * np.sin(h)
        lateral = -dx * np.sin(h) + dy * np.cos(h)
        return i, float(self.s[i] + along) % self.length_m, float(lateral)

    def curvature(self) -> np.ndarray:
        """Signed curvature (1/m) at every point."""
        h = np.unwrap(self.heading(np.arange(len(self.centre))))
        return np.gradient(h) / SPACING_M


def make_track(name: str, radius: float, harmonics: list[tuple[int, float, float]], half_width_m: float,
               road_rgb, line_rgb, ground_rgb) -> Track:
    theta = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    r = radius + sum(a * np.cos(k * theta + phi) for k, a, phi in harmonics)
    pts = np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1)
    seg = np.linalg.norm(np.diff(pts, axis=0, append=pts[:1]), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(s[-1])
    n = int(length / SPACING_M)
    s_new = np.arange(n) * (length / n)
    closed = np.vstack([pts, pts[:1]])
    centre = np.stack([np.interp(s_new, s, closed[:, 0]), np.interp(s_new, s, closed[:, 1])], axis=1)
    return Track(name, centre, s_new, length, half_width_m, tuple(road_rgb), tuple(line_rgb), tuple(ground_rgb))


TRACKS: dict[str, Track] = {
    # gentle bends, grey asphalt between green verges
    "lake": make_track("lake", 60.0, [(2, 10.0, 0.0), (3, 4.0, 1.0)], 4.0, (105, 105, 108), (235, 235, 235), (70, 130, 55)),
    # more and tighter bends, dark asphalt in a forest
    "jungle": make_track("jungle", 55.0, [(3, 9.0, 0.5), (5, 3.0, 2.0)], 3.6, (70, 70, 75), (230, 210, 90), (35, 80, 40)),
    # long sweeping curves, dusty road on sand
    "desert": make_track("desert", 70.0, [(2, 18.0, 0.3), (4, 4.0, 1.5)], 4.4, (150, 125, 95), (245, 245, 240), (200, 170, 120)),
}
