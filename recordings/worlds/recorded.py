"""A recorded world: a Udacity recording replayed closed loop, after NVIDIA's PilotNet simulator
(Bojarski et al. 2016, "End to End Learning for Self-Driving Cars").

The virtual car follows the recorded drive at the recorded speed (it does not brake or
accelerate: the recorded speed is used whatever throttle comes back). Its deviation from the
recorded path, lateral offset (m, + left) and heading error (rad, + left), evolves with the
difference between the controller's steering and the recorded one, through bidil-sim's
kinematic bicycle model (wheelbase 2.6 m, 25 degrees at full steering):

    heading' = v / wheelbase * (tan(delta_model) - tan(delta_recorded)),   offset' = v * sin(heading)

Each frame is the recorded view warped to that deviation (recordings.worlds.geometry): from the
nearest of the three cameras, moved by the rest of the offset over the ground plane and turned
by the heading error. At zero deviation the recorded centre JPEG is sent as it is.

An intervention is counted when |offset| > 1 m or |heading error| > 30 degrees; the car is then
put back on the recorded pose. autonomy = (1 - interventions x 6 s / elapsed s) x 100%, NVIDIA's
figure (it goes below 0 with more than one intervention per 6 s). Recording pauses (gaps, as
bidil-train cuts them) put the car back on the recorded pose too, and do not count as elapsed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from models.preprocess import read_image
from recordings.car import MPH, STEER_LIMIT_DEG, WHEELBASE_M
from recordings.driver import Observation, encode_jpeg
from recordings.logs.driving_log import DrivingLog, read_driving_log
from recordings.worlds.geometry import UDACITY_CAMERA, CameraGeometry, warp

MAX_OFFSET_M = 1.0
MAX_HEADING_DEG = 30.0
INTERVENTION_S = 6.0      # NVIDIA's time charged per intervention
PHYSICS_DT_S = 1.0 / 60.0
DEFAULT_DT_S = 1.0 / 15.0  # a frame period where the log has no timestamps


@dataclass
class FrameRecord:
    """One row of the closed-loop report."""

    frame: int
    image: str
    time_s: float
    recorded_steering: float
    steering: float
    view_offset_m: float     # the deviation the frame was synthesised at
    view_heading_deg: float
    camera: str
    offset_m: float          # the deviation after the frame's steering (before a reset)
    heading_deg: float
    intervention: bool


@dataclass
class RecordedWorld:
    log: DrivingLog
    geometry: CameraGeometry = UDACITY_CAMERA
    max_offset_m: float = MAX_OFFSET_M
    max_heading_deg: float = MAX_HEADING_DEG
    frames: int | None = None
    val_frac: float | None = None   # drive only the held-out part: the last val_frac of the rows
    offset_m: float = 0.0
    heading_rad: float = 0.0
    sim_time_s: float = 0.0
    rows: list[FrameRecord] = field(default_factory=list)
    _i: int = 0
    _steering: float = 0.0
    _camera: str = "center"

    @classmethod
    def from_dir(cls, log_dir: str | Path, **kw) -> "RecordedWorld":
        return cls(read_driving_log(log_dir), **kw)

    def __post_init__(self) -> None:
        from models.dataset import gap_threshold_s, val_start

        rows = self.log.frames[val_start(self.log.frames, self.val_frac):] if self.val_frac else self.log.frames
        self.todo = rows[: self.frames] if self.frames else rows
        if not self.todo:
            raise ValueError(f"{self.log.root}: no usable frames")
        t = np.array([f.timestamp_s if f.timestamp_s is not None else np.nan for f in self.todo])
        if np.isnan(t).any():
            t = np.arange(len(self.todo)) * DEFAULT_DT_S
        self.t = t
        self.gap_s = gap_threshold_s(t) if len(t) > 2 else 1.0

    # --- the world ---------------------------------------------------------------------
    def done(self) -> bool:
        return self._i >= len(self.todo)

    def view(self) -> tuple[np.ndarray | None, str]:
        """The synthesised RGB view at the current frame and deviation (see view_at)."""
        return self.view_at(self._i, self.offset_m, self.heading_rad)

    def view_at(self, i: int, offset_m: float, heading_rad: float) -> tuple[np.ndarray | None, str]:
        """The RGB view of frame i from a car offset_m to the left of the recorded path, turned
        heading_rad to the left, and the camera it came from (None at zero deviation: the recorded
        centre frame is used as it is)."""
        f = self.todo[i]
        if offset_m == 0.0 and heading_rad == 0.0:
            return None, "center"
        cams = {"center": (f.center, 0.0)}
        if f.left is not None:
            cams["left"] = (f.left, self.geometry.side_offset_m)
        if f.right is not None:
            cams["right"] = (f.right, -self.geometry.side_offset_m)
        name = min(cams, key=lambda c: abs(offset_m - cams[c][1]))
        path, at = cams[name]
        image, _ = warp(read_image(path), self.geometry, offset_m - at, heading_rad)
        return image, name

    def observe(self) -> Observation:
        f = self.todo[self._i]
        image, self._camera = self.view()
        jpeg = f.center.read_bytes() if image is None else encode_jpeg(image)
        return Observation(jpeg, self._steering * STEER_LIMIT_DEG, f.throttle, f.speed_mph,
                           {"frame": self._i, "recorded_steering": f.steering, "image": image})

    def advance(self, steering: float, throttle: float) -> None:
        """Move the virtual car to the next frame's time with `steering` (normalised, + right);
        throttle is ignored: the car keeps the recorded speed."""
        f = self.todo[self._i]
        steering = max(-1.0, min(1.0, float(steering))) if math.isfinite(steering) else 0.0
        self._steering = steering
        seen = (self.offset_m, math.degrees(self.heading_rad))
        intervention = False
        last = self._i + 1 >= len(self.todo)
        dt = DEFAULT_DT_S if last else float(self.t[self._i + 1] - self.t[self._i])
        if not last and dt > self.gap_s:  # a recording pause: back on the recorded pose, not elapsed
            self.offset_m = self.heading_rad = 0.0
        else:
            dt = min(max(dt, 0.0), 0.5)
            v = f.speed_mph * MPH
            tan_m = math.tan(-steering * math.radians(STEER_LIMIT_DEG))
            tan_r = math.tan(-max(-1.0, min(1.0, f.steering)) * math.radians(STEER_LIMIT_DEG))
            n = max(1, round(dt / PHYSICS_DT_S))
            for _ in range(n):
                self.heading_rad += v / WHEELBASE_M * (tan_m - tan_r) * dt / n
                self.offset_m += v * math.sin(self.heading_rad) * dt / n
            self.sim_time_s += dt
            if abs(self.offset_m) > self.max_offset_m or abs(math.degrees(self.heading_rad)) > self.max_heading_deg:
                intervention = True
        self.rows.append(FrameRecord(self._i, f.center.name, round(self.sim_time_s, 4), f.steering, steering,
                                     *seen, self._camera, self.offset_m, math.degrees(self.heading_rad),
                                     intervention))
        if intervention:
            self.offset_m = self.heading_rad = 0.0
        self._i += 1

    # --- results -----------------------------------------------------------------------
    def summary(self) -> dict:
        offsets = np.abs([r.offset_m for r in self.rows]) if self.rows else np.zeros(1)
        n = sum(r.intervention for r in self.rows)
        elapsed = max(self.sim_time_s, 1e-9)
        return {"log": str(self.log.root), "frames": len(self.rows), "elapsed_s": round(self.sim_time_s, 2),
                "interventions": n, "autonomy_pct": round((1.0 - n * INTERVENTION_S / elapsed) * 100.0, 2),
                "mean_abs_offset_m": round(float(offsets.mean()), 4), "max_abs_offset_m": round(float(offsets.max()), 4),
                "speed": "recorded", "geometry": self.geometry.to_dict()}


def plot_offsets(world: RecordedWorld, path: Path) -> None:
    """The lateral offset along the drive, the 1 m limits and the interventions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = world.summary()
    x = [r.frame for r in world.rows]
    fig, ax = plt.subplots(figsize=(10, 3.6), dpi=100)
    ax.plot(x, [r.offset_m for r in world.rows], color="#1971c2", lw=1.2, label="lateral offset (m, + left)")
    for y in (world.max_offset_m, -world.max_offset_m):
        ax.axhline(y, color="#868e96", lw=0.8, ls="--")
    hits = [r for r in world.rows if r.intervention]
    if hits:
        ax.scatter([r.frame for r in hits], [r.offset_m for r in hits], color="#e03131", zorder=3, s=18,
                   label=f"interventions ({len(hits)})")
    ax.set_xlabel("frame")
    ax.set_ylabel("offset from the recorded path (m)")
    ax.set_title(f"{Path(s['log']).name}: autonomy {s['autonomy_pct']:.1f}%, {s['interventions']} interventions "
                 f"in {s['elapsed_s']:.0f} s, mean |offset| {s['mean_abs_offset_m']:.2f} m")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def frame_strip(world: RecordedWorld, path: Path, count: int = 6) -> None:
    """A PNG of `count` synthesised frames, those seen at the largest deviations (spread over the
    drive), each captioned with its frame, offset, heading error and source camera."""
    rows = sorted(world.rows, key=lambda r: -abs(r.view_offset_m))
    picked: list[FrameRecord] = []
    for r in rows:
        if all(abs(r.frame - p.frame) > len(world.rows) // (2 * count) for p in picked):
            picked.append(r)
        if len(picked) == count:
            break
    tiles = []
    for r in sorted(picked, key=lambda r: r.frame):
        image, cam = world.view_at(r.frame, r.view_offset_m, math.radians(r.view_heading_deg))
        image = read_image(world.todo[r.frame].center) if image is None else image
        tile = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
        cv2.putText(tile, f"#{r.frame} {r.view_offset_m:+.2f} m {r.view_heading_deg:+.1f} deg ({cam})", (4, 14),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    rows_of = [np.hstack(tiles[i:i + 3] + [np.zeros_like(tiles[0])] * (3 - len(tiles[i:i + 3])))
               for i in range(0, len(tiles), 3)]
    cv2.imwrite(str(path), np.vstack(rows_of))
