"""A camera renderer for the headless simulator: 320x160 RGB frames from the car's pose.

Ground-plane projection with numpy: each image row below the horizon is a distance ahead,
each column a lateral position. The road's edges and lines are the centre line offset across
the road (perpendicular to it); each, ahead of the car in the camera's frame, gives its
position per row, so the road keeps its true width when the car is turned against it. Weather
and lighting change the palette, the haze, the light (night: headlights only) and add rain
streaks. Left and right cameras sit 1.2 m to
either side of the centre one, as the Udacity simulator's do.
"""

from __future__ import annotations

import numpy as np

from recordings.worlds.synthetic.track import Track

W, H = 320, 160
HORIZON = 62
FOCAL_PX = 260.0
CAMERA_HEIGHT_M = 1.3
VIEW_M = 90.0
SIDE_CAMERA_M = 1.2
WEATHERS = ("day", "dusk", "night", "rain")
_SKY = {"day": ((150, 190, 235), (205, 220, 240)), "dusk": ((70, 60, 110), (240, 150, 90)),
        "night": ((5, 8, 20), (20, 25, 40)), "rain": ((120, 125, 130), (160, 165, 170))}
_LIGHT = {"day": 1.0, "dusk": 0.7, "night": 0.18, "rain": 0.75}

_RAIN_STREAKS = np.random.default_rng(1).random((8, H, W)) < 0.015  # a few precomputed rain layers
_rows = np.arange(HORIZON + 1, H)
_z = FOCAL_PX * CAMERA_HEIGHT_M / (_rows - HORIZON)           # metres ahead of each row
_cols = (np.arange(W) - W / 2) / FOCAL_PX                     # lateral metres per metre ahead


def render(track: Track, x: float, y: float, yaw: float, weather: str = "day", camera: str = "center",
           index_hint: int | None = None, rng: np.random.Generator | None = None) -> np.ndarray:
    """The RGB uint8 (160, 320, 3) view from the car at (x, y) metres, heading yaw radians."""
    if weather not in WEATHERS:
        raise ValueError(f"weather must be one of {WEATHERS}")
    shift = {"center": 0.0, "left": SIDE_CAMERA_M, "right": -SIDE_CAMERA_M}[camera]
    cx, cy = x - shift * np.sin(yaw), y + shift * np.cos(yaw)  # +left of the heading
    i0 = track.nearest(cx, cy, index_hint)
    ahead = (i0 + np.arange(int(VIEW_M / 0.5) + 40)) % len(track.centre)
    h = track.heading(ahead)
    normal = np.stack([np.sin(h), -np.cos(h)], axis=1)       # unit normal, to the right of the road
    c, s = np.cos(yaw), np.sin(yaw)
    px_m = _cols[None, :] * _z[:, None]                       # each pixel's metres to the right of the camera

    def line(offset_m: float):
        """The line `offset_m` to the right of the centre line (measured across the road), per
        image row: its metres to the right of the camera, whether it reaches that far, and its
        points' forward distances and the mask of those that run away from the camera."""
        d = track.centre[ahead] + offset_m * normal - (cx, cy)
        u = d[:, 0] * c + d[:, 1] * s                         # forward
        v = d[:, 0] * s - d[:, 1] * c                         # to the right
        keep = u >= np.maximum.accumulate(u)                  # the part of the road that runs away
        return np.interp(_z, u[keep], v[keep]), _z <= u[keep].max(), u, keep

    def between(lo_m: float, hi_m: float) -> np.ndarray:
        return (px_m > line(lo_m)[0][:, None]) & (px_m < line(hi_m)[0][:, None])

    _, visible, u, keep = line(0.0)
    along = np.interp(_z, u[keep], (track.s[ahead] + np.where(ahead < i0, track.length_m, 0.0))[keep])
    hw = track.half_width_m
    road = between(-hw, hw) & visible[:, None]
    edge = road & (between(-(hw - 0.13), -(hw - 0.37)) | between(hw - 0.37, hw - 0.13))
    dash = road & between(-0.1, 0.1) & ((along[:, None] % 6.0) < 3.0)
    texture = 0.85 + 0.15 * np.sin(_z[:, None] * 1.7 + np.arange(W)[None, :] * 0.05)
    ground = np.array(track.ground_rgb, np.float32) * texture[..., None]
    img_ground = np.where(road[..., None], np.array(track.road_rgb, np.float32), ground)
    img_ground = np.where((edge | dash)[..., None], np.array(track.line_rgb, np.float32), img_ground)
    top, bottom = (np.array(c, np.float32) for c in _SKY[weather])
    haze = np.clip((_z - 35.0) / 55.0, 0, 1)[:, None, None]
    img_ground = img_ground * _LIGHT[weather] * (1 - haze) + bottom * haze
    if weather == "night":  # headlights: a bright cone near the car
        cone = np.exp(-(_z[:, None] / 18.0) ** 2 - (_cols[None, :] * 2.2) ** 2)
        img_ground = img_ground * (1 + 4.5 * cone[..., None])
    img = np.empty((H, W, 3), np.float32)
    t = np.linspace(0, 1, HORIZON + 1)[:, None, None]
    img[: HORIZON + 1] = top * (1 - t) + bottom * t
    img[HORIZON + 1:] = img_ground
    if weather == "rain":
        streaks = _RAIN_STREAKS[int(rng.integers(8)) if rng is not None else int(abs(x * 7 + y * 3)) % 8]
        img[streaks] = img[streaks] * 0.5 + 110
        img = 0.85 * img + 0.15 * img.mean(axis=(0, 1))
    if rng is not None:
        img += rng.normal(0, 3, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)
