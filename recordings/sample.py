"""The project's own sample recording: synthetic road frames, made by this code, not copied.

    python -m recordings.sample recordings/sample      # regenerate (deterministic)

A perspective road (asphalt, edge lines, a dashed centre line, grass, sky) is drawn for a car
that follows a smoothly varying curvature and drifts off and back to the centre. The recorded
steering is what a simple expert would steer: towards the road ahead and back to the centre.
Frames are 320x160 RGB JPEGs at 15 Hz, in the simulator's driving_log.csv format.
"""

from __future__ import annotations

import argparse
from datetime import datetime, timedelta, timezone
from pathlib import Path

import cv2
import numpy as np

from recordings.driving_log import DrivingLogWriter

W, H = 320, 160
HORIZON = 62           # image row of the horizon
FOCAL = 260.0          # pixels
CAMERA_HEIGHT = 1.3    # metres
LANE_HALF_WIDTH = 3.6  # metres


def render_road(curvature: float, offset_m: float, heading: float, phase: float,
                rng: np.random.Generator | None = None) -> np.ndarray:
    """One RGB frame. curvature in 1/m (positive bends right), offset in m (positive: car right
    of the centre), heading in rad relative to the road, phase in m (moves the dashes)."""
    img = np.empty((H, W, 3), dtype=np.float32)
    sky = np.linspace(0, 1, HORIZON)[:, None, None]
    img[:HORIZON] = (150, 190, 235) * (1 - sky) + (205, 220, 240) * sky
    rows = np.arange(HORIZON + 1, H)
    z = FOCAL * CAMERA_HEIGHT / (rows - HORIZON)                 # ground distance of each row, m
    centre = 0.5 * curvature * z ** 2 - offset_m - heading * z    # road centre, lateral m
    cols = np.arange(W)[None, :]
    lateral = (cols - W / 2) * z[:, None] / FOCAL - centre[:, None]  # m from the road centre
    grass = np.array((70, 130, 55), np.float32) * (0.85 + 0.15 * np.sin(z[:, None] * 1.7 + cols * 0.05))[..., None]
    road = np.full((len(rows), W, 3), 105, np.float32)
    on_road = np.abs(lateral) < LANE_HALF_WIDTH
    edge = np.abs(np.abs(lateral) - (LANE_HALF_WIDTH - 0.25)) < 0.15
    dash = (np.abs(lateral) < 0.1) & (((z[:, None] + phase) % 6.0) < 3.0)
    ground = np.where(on_road[..., None], road, grass)
    haze = np.clip((z[:, None, None] - 40.0) / 60.0, 0, 1)  # far ground fades into the sky colour
    ground = ground * (1 - haze) + np.array((190, 205, 225), np.float32) * haze
    ground = np.where(((edge | dash) & on_road & (z[:, None] < 60))[..., None], np.float32(235), ground)
    img[HORIZON + 1:] = ground
    img[HORIZON] = img[HORIZON + 1]
    if rng is not None:
        img += rng.normal(0, 4, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def expert_steering(curvature: float, offset_m: float, heading: float) -> float:
    """Normalised steering [-1, 1] that follows the road and returns to its centre."""
    return float(np.clip(30.0 * curvature - 0.12 * offset_m - 0.9 * heading, -1.0, 1.0))


def make_sample(out_dir: str | Path, frames: int = 150, seed: int = 0, hz: float = 15.0) -> Path:
    """Write a deterministic synthetic recording of `frames` frames to `out_dir`."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / hz
    curvature = 0.008 * np.sin(2 * np.pi * t / 7.0) + 0.004 * np.sin(2 * np.pi * t / 2.9 + 1.0)
    offset = 1.2 * np.sin(2 * np.pi * t / 5.3)      # drifting off and recovering
    heading = 0.08 * np.cos(2 * np.pi * t / 5.3)
    speed = 9.0 + 0.5 * np.sin(2 * np.pi * t / 4.0)  # mph, around the server's default set speed
    start = datetime(2026, 1, 1, 12, 0, 0, tzinfo=timezone.utc)
    with DrivingLogWriter(out_dir, absolute_paths=False) as w:
        for i in range(frames):
            rgb = render_road(curvature[i], offset[i], heading[i], phase=t[i] * speed[i] * 0.447, rng=rng)
            ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
            assert ok
            w.write(jpeg.tobytes(), expert_steering(curvature[i], offset[i], heading[i]), 0.25, float(speed[i]),
                    when=start + timedelta(seconds=float(t[i])))
    return Path(out_dir)


if __name__ == "__main__":
    p = argparse.ArgumentParser(description="Write the synthetic sample recording.")
    p.add_argument("out_dir", type=Path)
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    print(make_sample(a.out_dir, a.frames, a.seed))
