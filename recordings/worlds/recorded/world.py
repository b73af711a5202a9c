"""A recorded world: a Udacity recording replayed closed loop, after NVIDIA's PilotNet simulator
(Bojarski et al. 2016) and MIT's VISTA (Amini et al. 2020).

- **The road.** The recording is a path (recordings.logs.path: distance, curvature and speed per
  row), with a centre line estimated from it (a low-pass that narrows in tight bends) and the
  road's half-width (recordings.worlds.recorded.road).
- **The car.** The virtual car drives along that path by distance, with the steering and throttle
  that come back, through bidil-sim's car (recordings.worlds.car): its speed follows the throttle
  (``speed_mode="server"``, the default) or is the recorded speed at its position
  (``"recorded"``, NVIDIA's convention). Its deviation from the path, lateral offset e (m, + left)
  and heading error psi (rad, + left), evolves in the path's frame:

      s' = v cos(psi) / (1 - k e),   psi' = v tan(delta) / wheelbase - k s',   e' = v sin(psi)

  (k the path's curvature at s, delta the car's steering angle), in 1/60 s physics steps.
- **Time.** Each frame advances 1/fps s of simulated time (default: the recording's median
  rate); the telemetry carries the car's speed, steering and throttle. With the recorded speed
  and no fps given, each frame instead advances to the next recorded row's time and place at the
  speed the path was built with, so the human's own steering retraces the recording exactly.
  With ``gaps=(lo, hi)`` the time between frames is instead a random whole number of frame
  periods from lo to hi (seeded by ``seed``): a slow or stalling simulator, where the car drives
  on with the last control until the next frame. Each telemetry carries the simulated clock,
  for a server that takes its dt from it (bidil-drive --sim-clock).
- **Camera noise.** With ``perturbation`` (models.perturb, bidil-eval --perturb's kinds) every
  frame is perturbed before it is encoded and sent, seeded by ``seed``: Lechner et al.'s noise
  test, closed loop.
- **The views.** Each frame is synthesised from the recorded row at or just behind the car's
  position: from the nearest of its three cameras, warped (recordings.logs.camera) forward for
  the rest of the way, sideways for the offset and turned for the heading. Ground that camera
  cannot see is filled from the other two cameras warped to the same pose, then from the centre
  frames of earlier rows (they saw the ground ahead from further back); pixels none sees get
  the mean colour of the seen pixels of their image row (a flat band, not the smear of repeated
  edge pixels). The car's own hood, in the Udacity cameras' bottom rows, is never warped: it is no
  source and stays where it is. At zero deviation the recorded JPEG is sent as it is.
- **Interventions.** Counted when the car's centre would leave the road, |e + c(s)| > the free
  half-width (c the human's offset from the centre line), or its heading error passes 30 degrees.
  The road reaches at least as far as the human drove: where the estimate puts the human past
  an edge (`human_past_edge_pct` of the rows; on the real jungle logs' tight bends), that edge
  is moved out to the human, so the recorded path itself is never charged. At an intervention
  the car is put back on the recorded path, keeping its speed, and the human drives the
  next 6 s (the car follows the recorded path whatever comes back, and nothing is charged):
  the takeover NVIDIA's formula charges, autonomy = (1 - interventions x 6 s / elapsed s) x
  100%, so one failure is charged once, not again at every frame while the car is still where
  it failed (`human_s` in the summary). `interventions_path` counts beside it
  the times the car went more than 1 m from the recorded path, NVIDIA's trigger (no reset).
- **Pauses.** Where the recording pauses (recordings.logs.segments), the car is put back on the
  recorded path where it resumes.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from models.preprocess import read_image
from recordings.driver import Observation, encode_jpeg
from recordings.logs.camera import UDACITY_CAMERA, CameraGeometry, fill_unseen, rgba, warp_ground_box, warp_rgba
from recordings.logs.driving_log import DrivingLog, read_driving_log
from recordings.logs.path import MPH, STEER_LIMIT_DEG, curvature, frame_rate, recorded_path
from recordings.logs.segments import val_start
from recordings.worlds.car import PHYSICS_DT_S, accelerate
from recordings.worlds.recorded.road import ROADS, Road, centre_offsets, image_centre_offsets, paint_centre_offsets

PATH_LIMIT_M = 1.0        # NVIDIA's intervention: this far from the recorded path
MAX_HEADING_DEG = 30.0
INTERVENTION_S = 6.0      # NVIDIA's time charged per intervention
SPEED_MODES = ("server", "recorded")
FPS_RANGE = (10.0, 60.0)
EARLIER_ROWS, EARLIER_ROWS_STEP = 12, 4  # the centre frames of up to 12 rows back (every 4th) fill the ground too,
EARLIER_MIN_UNSEEN = 0.005                # while more than this share of the ground is unseen
SAME_POSE = (1e-3, 1e-6)  # m, rad: closer than this to a recorded row, its JPEG is sent as it is
IMAGE_CACHE = 48          # decoded camera images kept


@dataclass
class FrameRecord:
    """One row of the closed-loop report (distances m, angles degrees, speed mph, time s)."""

    frame: int
    row: int                 # the recorded row the view was synthesised from
    image: str
    time_s: float
    speed_mph: float
    recorded_steering: float
    steering: float
    throttle: float
    view_forward_m: float    # the pose the frame was synthesised at, from the row's centre camera
    view_offset_m: float
    view_heading_deg: float
    camera: str
    filled_pct: float        # pixels taken from the other cameras and earlier rows' frames
    fill_pct: float          # pixels no camera saw
    offset_m: float          # from the recorded path, after the frame's control (before a reset)
    heading_deg: float
    centre_offset_m: float   # from the estimated centre line
    intervention: bool
    human: bool = False      # the human drove this frame (the INTERVENTION_S after an intervention)


@dataclass
class RecordedWorld:
    log: DrivingLog
    geometry: CameraGeometry = UDACITY_CAMERA
    road: Road = field(default_factory=lambda: ROADS["lake"])
    speed_mode: str = "server"
    fps: float | None = None          # frames per simulated second (default: the recording's)
    frames: int | None = None         # frames to drive at most
    val_frac: float | None = None     # drive only the held-out part: the last val_frac of the rows
    max_heading_deg: float = MAX_HEADING_DEG
    gaps: tuple[int, int] | None = None  # frame periods between frames, drawn from lo..hi (irregular frames)
    perturbation: object | None = None  # camera noise on every frame sent: a models.perturb.Perturbation (.apply, .name)
    seed: int = 0                     # for the gaps and the noise
    rows: list[FrameRecord] = field(default_factory=list)

    @classmethod
    def from_dir(cls, log_dir: str | Path, **kw) -> "RecordedWorld":
        return cls(read_driving_log(log_dir), **kw)

    def __post_init__(self) -> None:
        if self.speed_mode not in SPEED_MODES:
            raise ValueError(f"speed mode must be one of {SPEED_MODES}, got {self.speed_mode!r}")
        rows = self.log.frames[val_start(self.log.frames, self.val_frac):] if self.val_frac else self.log.frames
        self.todo = rows
        if len(rows) < 2:
            raise ValueError(f"{self.log.root}: fewer than 2 usable frames")
        self.path = recorded_path(rows)
        if self.path.s[-1] <= 0 and all(hi - lo < 2 for lo, hi in self.path.segments):
            raise ValueError(f"{self.log.root}: the recording does not move")
        self.centre = centre_offsets(self.path, self.road.centre_window_m, self.road.centre_max_turn_deg)
        if self.road.centre == "images":
            self.centre = image_centre_offsets(rows, self.path, self.geometry, self.road.half_width_m, fallback=self.centre)
        elif self.road.centre == "paint":
            self.centre = paint_centre_offsets(rows, self.path, self.geometry, self.road.half_width_m,
                                               fallback=self.centre)
        self.row_locked = self.speed_mode == "recorded" and self.fps is None  # one frame per recorded row
        self.fps = float(self.fps or np.clip(frame_rate(self.path.t), *FPS_RANGE))
        if not FPS_RANGE[0] <= self.fps <= FPS_RANGE[1]:
            raise ValueError(f"fps must be in {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g}, got {self.fps:g}")
        if self.gaps is not None and not 1 <= self.gaps[0] <= self.gaps[1]:
            raise ValueError(f"gaps must be 1 <= lo <= hi frame periods, got {self.gaps}")
        if self.gaps is not None and self.row_locked:
            raise ValueError("gaps need a frame rate: give fps, or the server's speed")
        self._rng = np.random.default_rng(self.seed)
        self.segment = 0
        lo, _ = self.path.segments[0]
        self.s = float(self.path.s[lo])
        self.offset_m = self.heading_rad = 0.0
        self.v = float(self.path.speed[lo]) if self.speed_mode == "recorded" else 0.0
        self.sim_time_s = 0.0
        self.interventions_path = 0
        self._away = False          # more than PATH_LIMIT_M from the path now
        self._human_until = -1.0    # simulated time until which the human drives, after an intervention
        self._human_s = 0.0         # simulated seconds the human drove
        self._ended = False
        self._row = lo
        self._steering = self._throttle = 0.0
        self._images: OrderedDict[tuple[int, str], np.ndarray] = OrderedDict()  # the least recently used go
        self._view: tuple = ()

    # --- the path ----------------------------------------------------------------------
    def row(self) -> int:
        if self.row_locked:
            return self._row
        lo, hi = self.path.segments[self.segment]
        return self.path.row_at(lo, hi, self.s)

    def centre_at(self, s: float) -> float:
        lo, hi = self.path.segments[self.segment]
        return float(np.interp(s, self.path.s[lo:hi], self.centre[lo:hi]))

    def pose_from_row(self, i: int) -> tuple[float, float, float]:
        """The car's camera pose relative to row i's centre camera: (forward m, left m, turned
        left rad), along the arc the row's curvature draws, plus the car's offset and heading."""
        f = self.s - float(self.path.s[i])
        k = float(self.path.curvature[i])
        turn = k * f
        fwd, left = (math.sin(turn) / k, (1 - math.cos(turn)) / k) if abs(k) > 1e-9 else (f, 0.0)
        return fwd - self.offset_m * math.sin(turn), left + self.offset_m * math.cos(turn), turn + self.heading_rad

    def pose_from_earlier_row(self, i: int, j: int, pose: tuple[float, float, float]) -> tuple[float, float, float]:
        """`pose` (forward, left, turn) relative to row i, as seen from an earlier row j of its segment."""
        p = self.path
        c, s = math.cos(p.heading[i]), math.sin(p.heading[i])
        x = p.x[i] + pose[0] * c - pose[1] * s - p.x[j]
        y = p.y[i] + pose[0] * s + pose[1] * c - p.y[j]
        cj, sj = math.cos(p.heading[j]), math.sin(p.heading[j])
        return x * cj + y * sj, -x * sj + y * cj, float(p.heading[i] - p.heading[j]) + pose[2]

    def off_road(self, position_m: float, human_m: float) -> bool:
        """Whether the car's centre, position_m left of the estimated centre line, is off the
        road; the road reaches at least as far as the human drove (human_m: the human's offset
        there), so a centre-line estimate that puts the human past an edge moves that edge out."""
        edge = self.road.free_half_width_m
        return position_m > max(edge, human_m) or position_m < min(-edge, human_m)

    @property
    def human_driving(self) -> bool:
        """Whether the human drives now: for INTERVENTION_S after an intervention the car follows
        the recorded path whatever comes back (NVIDIA's 6 s per intervention is that takeover)."""
        return self.sim_time_s < self._human_until - 1e-9

    # --- the world ---------------------------------------------------------------------
    def done(self) -> bool:
        return self._ended or (self.frames is not None and len(self.rows) >= self.frames)

    def image(self, i: int, camera: str) -> np.ndarray | None:
        """Row i's image from `camera` as RGBA (recordings.worlds.recorded.geometry.rgba), cached."""
        key = (i, camera)
        if key in self._images:
            self._images.move_to_end(key)
        else:
            path = getattr(self.todo[i], camera)
            if path is None:
                return None
            self._images[key] = rgba(read_image(path), self.geometry)
            if len(self._images) > IMAGE_CACHE:
                self._images.popitem(last=False)
        return self._images[key]

    def view_at(self, i: int, forward_m: float, offset_m: float, heading_rad: float):
        """(RGB view or None at row i's own pose, source camera, share filled from the other
        cameras, share no camera saw) of a camera forward_m ahead of row i's centre camera,
        offset_m to its left, turned heading_rad to the left."""
        if abs(forward_m) < SAME_POSE[0] and abs(offset_m) < SAME_POSE[0] and abs(heading_rad) < SAME_POSE[1]:
            return None, "center", 0.0, 0.0
        side = self.geometry.side_offset_m
        cams = sorted((c for c in (("center", 0.0), ("left", side), ("right", -side))
                       if getattr(self.todo[i], c[0]) is not None), key=lambda c: abs(offset_m - c[1]))
        out = warp_rgba(self.image(i, cams[0][0]), self.geometry, offset_m - cams[0][1], heading_rad, forward_m)
        valid = out[..., 3] == 255
        primary = valid.copy()
        top = int(math.ceil(self.geometry.horizon_row))  # the sky is the same from every camera: fill the ground
        bottom = min(out.shape[0], int(self.geometry.hood_row))  # the car's hood stays where it is
        lo, _ = self.path.segment_of(i)
        earlier = [(i, name, (forward_m, offset_m - at, heading_rad)) for name, at in cams[1:]]
        earlier += [(j, "center", self.pose_from_earlier_row(i, j, (forward_m, offset_m, heading_rad)))
                    for j in range(i - EARLIER_ROWS_STEP, max(lo, i - EARLIER_ROWS) - 1, -EARLIER_ROWS_STEP)
                    if getattr(self.todo[j], "center") is not None]
        for j, name, (fwd, left, turn) in earlier:
            rows = np.flatnonzero(~valid[top:bottom].all(axis=1))
            if not len(rows) or (j != i and (~valid[top:bottom]).mean() < EARLIER_MIN_UNSEEN):
                break
            cols = np.flatnonzero(~valid[top:bottom].all(axis=0))
            box = (top + rows[0], top + rows[-1] + 1, cols[0], cols[-1] + 1)
            view = warp_ground_box(self.image(j, name), self.geometry, box, left, turn, fwd)
            sub_out, sub_valid = out[box[0]:box[1], box[2]:box[3]], valid[box[0]:box[1], box[2]:box[3]]
            new = (view[..., 3] == 255) & ~sub_valid
            np.copyto(sub_out, view, where=new[..., None])
            sub_valid |= new
        filled = float((valid & ~primary)[:bottom].mean())
        unseen = float(1.0 - valid[:bottom].mean())
        out = fill_unseen(out)
        if bottom < out.shape[0]:
            hood = self.image(i, "center" if self.todo[i].center is not None else cams[0][0])
            out[bottom:] = hood[bottom:, :, :3]
        return out, cams[0][0], filled, unseen

    def observe(self) -> Observation:
        i = self.row()
        pose = self.pose_from_row(i)
        image, camera, filled, fill = self.view_at(i, *pose)
        self._view = (i, pose, camera, filled, fill, image)
        f = self.todo[i]
        if self.perturbation is not None:
            image = self.perturbation.apply(cv2.cvtColor(self.image(i, "center"), cv2.COLOR_RGBA2RGB)
                                            if image is None else image, self._rng)
        jpeg = f.center.read_bytes() if image is None else encode_jpeg(image)
        return Observation(jpeg, self._steering * STEER_LIMIT_DEG, self._throttle, self.v / MPH,
                           {"frame": len(self.rows), "row": i, "recorded_steering": f.steering, "image": image},
                           self.sim_time_s if self.gaps is not None else None)

    def locate(self) -> None:
        """Where the car is, for a driver that needs no frame (the path's expert,
        recordings/expert.py): what observe() sets for advance(), without the view."""
        i = self.row()
        self._view = (i, self.pose_from_row(i), "center", 0.0, 0.0, None)

    def advance(self, steering: float, throttle: float) -> None:
        """Drive 1/fps s with `steering` (normalised, + right) and `throttle` (-1..1, negative
        brakes; used in the server speed mode)."""
        steering = max(-1.0, min(1.0, float(steering))) if math.isfinite(steering) else 0.0
        throttle = max(-1.0, min(1.0, float(throttle))) if math.isfinite(throttle) else 0.0
        self._steering, self._throttle = steering, throttle
        i, (fwd, left, turn), camera, filled, fill, _ = self._view
        path = self.path
        lo, hi = path.segments[self.segment]
        if self.row_locked and i + 1 < hi:  # to the next row's time and place, as NVIDIA replays
            dt = float(path.t[i + 1] - path.t[i])
        else:
            dt = (1 if self.gaps is None else int(self._rng.integers(self.gaps[0], self.gaps[1] + 1))) / self.fps
        n = max(1, round(dt / PHYSICS_DT_S))
        human = self.human_driving
        self._human_s += dt if human else 0.0
        k_car = curvature(steering)
        intervention = False
        for _ in range(n):
            j = path.row_at(lo, hi, self.s)
            if human:  # the human's own line: the path's curvature
                k_car = float(path.curvature[j])
            if self.row_locked:
                self.v = float(0.5 * (path.speed[i] + path.speed[min(i + 1, hi - 1)]))
            elif self.speed_mode == "recorded":
                self.v = float(np.interp(self.s, path.s[lo:hi], path.speed[lo:hi]))
            else:
                self.v = accelerate(self.v, throttle, dt / n)
            k = float(path.curvature[j])
            s_dot = self.v * math.cos(self.heading_rad) / max(1e-3, 1.0 - k * self.offset_m)
            self.heading_rad += (self.v * k_car - k * s_dot) * dt / n
            self.offset_m += self.v * math.sin(self.heading_rad) * dt / n
            self.s += s_dot * dt / n
            if self.s >= path.s[hi - 1] and not self.row_locked:
                break
            there = self.centre_at(self.s)
            if not human and (self.off_road(self.offset_m + there, there)
                              or abs(math.degrees(self.heading_rad)) > self.max_heading_deg):
                intervention = True
                break
        self.sim_time_s += dt
        centre_offset = self.offset_m + self.centre_at(self.s)
        if self.row_locked:  # the integration drifts by rounding only: snap to the row
            self._row = i + 1
            self.s = float(path.s[min(i + 1, hi - 1)])
        away = abs(self.offset_m) > PATH_LIMIT_M
        self.interventions_path += away and not self._away
        self._away = away
        f = self.todo[i]
        self.rows.append(FrameRecord(
            len(self.rows), i, f.center.name, round(self.sim_time_s, 4), round(self.v / MPH, 3), f.steering, steering,
            throttle, round(fwd, 4), round(left, 4), round(math.degrees(turn), 3), camera, round(100 * filled, 2),
            round(100 * fill, 2), self.offset_m, math.degrees(self.heading_rad),
            centre_offset, intervention, human))
        if intervention:
            self.offset_m = self.heading_rad = 0.0
            self._away = False
            self._human_until = self.sim_time_s + INTERVENTION_S
        if (self._row >= hi) if self.row_locked else (self.s >= path.s[hi - 1]):  # a segment's end: the next one
            if self.segment + 1 < len(path.segments):
                self.segment += 1
                self._row = path.segments[self.segment][0]
                self.s = float(path.s[self._row])
                self.offset_m = self.heading_rad = 0.0
                self._away = False
            else:
                self._ended = True

    # --- results -----------------------------------------------------------------------
    def summary(self) -> dict:
        rows = self.rows or []
        offsets = np.abs([r.offset_m for r in rows]) if rows else np.zeros(1)
        centre = np.abs([r.centre_offset_m for r in rows]) if rows else np.zeros(1)
        n = sum(r.intervention for r in rows)
        elapsed = max(self.sim_time_s, 1e-9)
        steer = np.array([r.steering for r in rows]) if rows else np.zeros(1)
        change = float(np.abs(np.diff(steer)).sum())
        beyond = np.abs(self.centre) > self.road.free_half_width_m
        return {"log": str(self.log.root), "frames": len(rows), "elapsed_s": round(self.sim_time_s, 2),
                "distance_m": round(self.driven_m(), 1),
                "interventions": n, "autonomy_pct": round((1.0 - n * INTERVENTION_S / elapsed) * 100.0, 2),
                "interventions_path": self.interventions_path,
                "autonomy_path_pct": round((1.0 - self.interventions_path * INTERVENTION_S / elapsed) * 100.0, 2),
                "mean_abs_offset_m": round(float(offsets.mean()), 4), "max_abs_offset_m": round(float(offsets.max()), 4),
                "mean_abs_centre_offset_m": round(float(centre.mean()), 4),
                "mean_speed_mph": round(float(np.mean([r.speed_mph for r in rows])) if rows else 0.0, 2),
                "human_s": round(self._human_s, 2),
                "mean_abs_steering_change": round(change / (len(steer) - 1) if len(steer) > 1 else 0.0, 4),
                "steering_change_per_s": round(change / elapsed, 4),
                "sign_flip_pct": round(100.0 * float((steer[1:] * steer[:-1] < 0).mean()) if len(steer) > 1 else 0.0, 2),
                "filled_pct": round(float(np.mean([r.filled_pct for r in rows])) if rows else 0.0, 3),
                "fill_pct": round(float(np.mean([r.fill_pct for r in rows])) if rows else 0.0, 3),
                "speed_mode": self.speed_mode, "fps": round(self.fps, 3), "gaps": self.gaps,
                "perturbation": None if self.perturbation is None else self.perturbation.name,
                "road_half_width_m": self.road.half_width_m, "free_half_width_m": self.road.free_half_width_m,
                "centre_line": self.road.centre, "human_past_edge_pct": round(100.0 * float(beyond.mean()), 2),
                "geometry": self.geometry.to_dict()}

    def driven_m(self) -> float:
        """Distance driven along the recorded path (m), pauses skipped."""
        done = sum(float(self.path.s[hi - 1] - self.path.s[lo]) for lo, hi in self.path.segments[:self.segment])
        return done + self.s - float(self.path.s[self.path.segments[self.segment][0]])


def plot_offsets(world: RecordedWorld, path: Path) -> None:
    """The offset from the estimated centre line and from the recorded path along the drive, the
    road's free half-width and the interventions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = world.summary()
    x = [r.time_s for r in world.rows]
    fig, ax = plt.subplots(figsize=(10, 3.6), dpi=100)
    ax.plot(x, [r.centre_offset_m for r in world.rows], color="#1971c2", lw=1.2, label="from the centre line (m, + left)")
    ax.plot(x, [r.offset_m for r in world.rows], color="#868e96", lw=0.8, label="from the recorded path")
    for y in (world.road.free_half_width_m, -world.road.free_half_width_m):
        ax.axhline(y, color="#e8590c", lw=0.8, ls="--")
    hits = [r for r in world.rows if r.intervention]
    if hits:
        ax.scatter([r.time_s for r in hits], [r.centre_offset_m for r in hits], color="#e03131", zorder=3, s=18,
                   label=f"interventions ({len(hits)})")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("lateral offset (m)")
    ax.set_title(f"{Path(s['log']).name}: autonomy {s['autonomy_pct']:.1f}%, {s['interventions']} interventions "
                 f"({s['interventions_path']} at 1 m from the path) in {s['elapsed_s']:.0f} s, "
                 f"{s['speed_mode']} speed, {s['fps']:g} fps", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def frame_strip(world: RecordedWorld, path: Path, count: int = 6) -> None:
    """A PNG of `count` synthesised frames, those seen at the largest deviations (spread over the
    drive), each captioned with its frame, offset, heading error and source camera."""
    rows = sorted(world.rows, key=lambda r: -(abs(r.view_offset_m) + abs(r.view_heading_deg) / 10))
    picked: list[FrameRecord] = []
    for r in rows:
        if all(abs(r.frame - p.frame) > len(world.rows) // (2 * count) for p in picked):
            picked.append(r)
        if len(picked) == count:
            break
    tiles = []
    for r in sorted(picked, key=lambda r: r.frame):
        image, cam, _, _ = world.view_at(r.row, r.view_forward_m, r.view_offset_m, math.radians(r.view_heading_deg))
        image = read_image(world.todo[r.row].center) if image is None else image
        tile = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
        cv2.putText(tile, f"#{r.frame} {r.view_offset_m:+.2f} m {r.view_heading_deg:+.1f} deg ({cam}, fill {r.fill_pct:.0f}%)",
                    (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    rows_of = [np.hstack(tiles[i:i + 3] + [np.zeros_like(tiles[0])] * (3 - len(tiles[i:i + 3])))
               for i in range(0, len(tiles), 3)]
    cv2.imwrite(str(path), np.vstack(rows_of))
