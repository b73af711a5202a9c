"""The road as a recording alone tells it: a centre line estimated from the recorded path, and
the road's width measured from the camera images.

- **The recorded path** is recordings.logs.path.
- **The centre line.** Human drivers wander from the road's centre; over a few seconds they come
  back. The centre line is the recorded path low-passed over distance: at each row, a quadratic
  fitted (least squares) to the path's points within ``window_m`` (30 m) of it along the path, in
  x and in y. A quadratic follows a gentle bend, so the estimate does not cut corners as a plain
  moving average would; it cannot follow a hairpin, where the path turns by up to 260 degrees
  within those 60 m (the real jungle). So the window shrinks where the path's heading spans more
  than ``CENTRE_MAX_TURN_DEG`` (60 degrees) within it, to no less than 5 m (centre_windows):
  a tight bend is fitted over the part of it a quadratic can follow. The human's offset from the
  centre line (m, + left) is the path's signed distance from the fit at that row. The other estimate
  (``Road(centre="images")``, ``bidil-replay --centre images``) measures it in the images
  (image_centre_offsets): each frame's road edges where both are in view and as far apart as
  the road is wide, met with the path of the rows ahead. On bidil-sim's clean roads it is ten
  times closer to the truth than the low-pass; on the real jungle recordings its edges are not
  found reliably (hills, verges, shadows), so the low-pass is the lake's (docs/closed-loop.md).
  The third (``Road(centre="paint")``, the jungle's) reads a road's painted centre line
  (paint_centre_offsets): the run of paint nearest the car with asphalt on both sides, met with
  the path of the rows ahead the same way; its half-width is from that line to the edge lines
  (measure_paint_half_width). A two-lane road's middle is then where it is painted, not wherever
  the human drove: a driver who keeps a lane is not taken for its centre.
- **The road's width.** From the images, with the calibrated camera geometry: each centre frame
  is resampled onto the ground plane (a bird's-eye grid, 0.1 m cells from 4 to 16 m ahead). The
  road is the cells near the colour of the asphalt straight ahead (the car is on the road;
  within 2.5 times the asphalt's own median spread, at least 10) or paint (much brighter, at
  most 0.4 m wide: edge and centre lines); gaps up to ``BRIDGE_M`` between road cells count as
  road. Per grid row, its extent across the road (corrected for the road's direction) where
  both edges are in view; the half-width is half the median over rows and frames driven
  straight (|steering| <= 0.05). ``python -m recordings.worlds.recorded.road LOG...`` prints
  it; `ROADS` keeps the figures measured on the simulator's tracks.

An intervention is charged where the car's centre would leave the road: VISTA's rule (Amini et
al. 2020) counts the car's edge, half the road width less half the car width
(``free_half_width_m``); here the half car width is 0, the event bidil-sim counts as off the
road, so that the two worlds can be compared.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from recordings.logs.camera import CameraGeometry
from recordings.logs.path import RecordedPath

CAR_HALF_WIDTH_M = 0.0   # the rule is the car's centre, as bidil-sim counts off the road
CENTRE_WINDOW_M = 30.0   # the half-window of the centre line's low-pass, m along the path,
CENTRE_MAX_TURN_DEG = 60.0  # shrunk where the path turns more than this across it,
CENTRE_MIN_WINDOW_M = 5.0   # to no less than this
BRIDGE_M = 0.6           # gaps narrower than this between road cells count as road
MARKING_LUMA = 45.0      # paint: this much brighter (grey levels) than the asphalt ahead,
PAINT_MAX_M = 0.4        # and at most this wide
MIN_THRESHOLD = 10.0     # asphalt: within max(this, 2.5 x its own median spread) of the asphalt ahead (RGB distance)
STRAIGHT_STEER = 0.05
CENTRE_ESTIMATES = ("path", "images", "paint")
MIN_MEASUREMENTS = 3       # the image centre line: a row's offset needs this many measurements,
MEDIAN_ROWS = 5            # then a running median over this many rows
WIDTH_TOLERANCE = 0.15     # both edges found, this close (a share) to the road's width apart
CENTRE_PAINT_MAX_M = 0.6   # the painted centre line: at most this wide in the bird's-eye grid (blurred with distance)
PAINT_MEDIAN_ROWS = 51     # its offsets: a running median over this many rows (5 s at 10 fps, ~25 m on the jungle)
HUMAN_CORRIDOR_M = 2.5     # and clipped so that the human has at least this much road on each side


@dataclass(frozen=True)
class Road:
    """A track's road for the intervention rule: its (or its lane's) half-width (m) and how the
    centre line is estimated."""

    half_width_m: float
    car_half_width_m: float = CAR_HALF_WIDTH_M
    centre_window_m: float = CENTRE_WINDOW_M
    centre_max_turn_deg: float = CENTRE_MAX_TURN_DEG  # the window shrinks where the path turns more (360: never)
    centre: str = "path"     # the centre line from the path's low-pass (centre_offsets) or the images (image_centre_offsets)
    note: str = ""

    def __post_init__(self) -> None:
        if self.centre not in CENTRE_ESTIMATES:
            raise ValueError(f"centre must be one of {CENTRE_ESTIMATES}, got {self.centre!r}")

    @property
    def free_half_width_m(self) -> float:
        """How far (m) the car's centre may be from the centre line before it leaves the road."""
        return self.half_width_m - self.car_half_width_m


# Measured with `python -m recordings.worlds.recorded.road` on the named recordings (the calibrated
# Udacity geometry); see docs/closed-loop.md.
ROADS = {
    "lake": Road(3.99, note="Udacity lake track: ../shared/data/udacity/lake_curves and lake_recover together "
                            "(the 8 public lake recordings one by one: 3.34 to 4.10 m, median 3.62 m)"),
    "jungle": Road(5.1, centre="paint",
                   note="Udacity jungle track: its painted centre line to its edge lines on the two public jungle "
                        "recordings together (measure_paint_half_width), the whole road of two lanes; the centre "
                        "line found in the images, so a driver's lane is not taken for the road's middle"),
}


def track_road(track: str, centre_max_turn_deg: float | None = None) -> Road:
    """ROADS[track], with its centre line's fit narrowing past `centre_max_turn_deg` (None: the
    track's own, CENTRE_MAX_TURN_DEG; 360: never, the world before 2026-12-23)."""
    road = ROADS[track]
    return road if centre_max_turn_deg is None else dataclasses.replace(road, centre_max_turn_deg=centre_max_turn_deg)


def centre_windows(path: RecordedPath, window_m: float = CENTRE_WINDOW_M,
                   max_turn_deg: float = CENTRE_MAX_TURN_DEG, min_window_m: float = CENTRE_MIN_WINDOW_M) -> np.ndarray:
    """Each row's half-window (m along the path) for the centre line's fit: `window_m`, shrunk
    where the path's heading spans more than `max_turn_deg` within the window (a tight bend, or
    an S of two: a quadratic in distance follows a circle only over part of it), to no less than
    `min_window_m`. A keyboard driver's zigzag on a straight spans a few degrees: it keeps the
    whole window."""
    out = np.full(len(path.s), float(window_m))
    turn = math.radians(max_turn_deg)
    for lo, hi in path.segments:
        s, h = path.s[lo:hi], path.heading[lo:hi]
        for i in range(hi - lo):
            w = float(window_m)
            while w > min_window_m:
                a, b = int(np.searchsorted(s, s[i] - w, "left")), int(np.searchsorted(s, s[i] + w, "right"))
                if np.ptp(h[a:b]) <= turn:
                    break
                w = max(min_window_m, 0.8 * w)
            out[lo + i] = w
    return out


def centre_offsets(path: RecordedPath, window_m: float = CENTRE_WINDOW_M,
                   max_turn_deg: float = CENTRE_MAX_TURN_DEG) -> np.ndarray:
    """The human's offset from the estimated centre line at each row (m, + left; see the module's
    docstring). Rows of segments shorter than 10 m get 0."""
    out = np.zeros(len(path.s))
    windows = centre_windows(path, window_m, max_turn_deg)
    for lo, hi in path.segments:
        s = path.s[lo:hi]
        if hi - lo < 5 or s[-1] < 10.0:
            continue
        for i in range(hi - lo):
            w = windows[lo + i]
            a, b = int(np.searchsorted(s, s[i] - w, "left")), int(np.searchsorted(s, s[i] + w, "right"))
            u = s[a:b] - s[i]
            if len(u) < 3 or np.ptp(u) < 1.0:
                continue
            A = np.stack([np.ones_like(u), u, u * u], axis=1)
            cx, cy = np.linalg.lstsq(A, np.stack([path.x[lo + a:lo + b], path.y[lo + a:lo + b]], axis=1),
                                     rcond=None)[0][:2].T
            tangent = math.atan2(cy[1], cx[1])
            dx, dy = path.x[lo + i] - cx[0], path.y[lo + i] - cy[0]
            out[lo + i] = -dx * math.sin(tangent) + dy * math.cos(tangent)
    return out


def _measured_offsets(frames, path: RecordedPath, geometry: CameraGeometry, centre_of, ahead_m: tuple[float, float],
                      cell_m: float) -> np.ndarray:
    """Each row's offset of the human from the road's centre (m, + left), measured: every row's
    centre image gives the centre's lateral position per row of the bird's-eye grid `ahead_m`
    ahead (`centre_of(image, grid)`, m, + right of the camera, NaN where not found); the rows the
    human drives over in those metres are placed in that image's camera frame by the recorded
    path, and each one's lateral distance from the centre measured at its distance ahead is one
    measurement. A row's offset is the median of its measurements, NaN with fewer than
    ``MIN_MEASUREMENTS``."""
    from models.preprocess import read_image

    grid = ground_grid(geometry, ahead_m, cell_m=cell_m)
    found: list[list[float]] = [[] for _ in path.s]
    for lo, hi in path.segments:
        for i in range(lo, hi):
            if frames[i].center is None:
                continue
            centre = centre_of(read_image(frames[i].center), grid)                     # + right
            c, s = math.cos(path.heading[i]), math.sin(path.heading[i])
            for j in range(i + 1, hi):
                dx, dy = path.x[j] - path.x[i], path.y[j] - path.y[i]
                fwd, lat = dx * c + dy * s, -dx * s + dy * c      # lat: + left
                if fwd > ahead_m[1] or path.s[j] - path.s[i] > 2 * ahead_m[1]:
                    break
                r = int(round((fwd - ahead_m[0]) / cell_m))
                if 0 <= r < len(centre) and math.isfinite(centre[r]):
                    found[j].append(lat + float(centre[r]))
    return np.array([np.median(m) if len(m) >= MIN_MEASUREMENTS else np.nan for m in found])


def _running_median(a: np.ndarray, rows: int) -> np.ndarray:
    padded = np.pad(a, rows // 2, mode="edge")
    return np.median(np.lib.stride_tricks.sliding_window_view(padded, rows), axis=1)


def image_centre_offsets(frames, path: RecordedPath, geometry: CameraGeometry, half_width_m: float,
                         fallback: np.ndarray | None = None, ahead_m: tuple[float, float] = (4.0, 16.0),
                         cell_m: float = 0.1) -> np.ndarray:
    """The human's offset from the road's centre at each row (m, + left), measured in the images
    of the rows behind it (_measured_offsets): the centre 4 to 16 m ahead is the midpoint of the
    road's edges where both are found (road_edges) and lie the road's width apart (within
    ``WIDTH_TOLERANCE``). No extrapolation and no model of the bend; the image and the path meet
    where both are. A row's offset is the median of its measurements; rows with fewer than
    ``MIN_MEASUREMENTS`` take `fallback` (default: the path's low-pass, centre_offsets); then a
    running median over ``MEDIAN_ROWS`` rows. About 5 ms a row."""
    def centre_of(image, grid):
        left, right = road_edges(image, grid, cell_m=cell_m)
        centre = 0.5 * (left + right)
        centre[np.abs(right - left - 2 * half_width_m) > WIDTH_TOLERANCE * 2 * half_width_m] = np.nan
        return centre

    fallback = centre_offsets(path) if fallback is None else fallback
    measured = _measured_offsets(frames, path, geometry, centre_of, ahead_m, cell_m)
    out = fallback.copy()
    for lo, hi in path.segments:
        seg = measured[lo:hi]
        out[lo:hi] = _running_median(np.where(np.isfinite(seg), seg, fallback[lo:hi]), MEDIAN_ROWS)
    return out


def paint_lines(image: np.ndarray, grid, cell_m: float = 0.1) -> tuple[np.ndarray, list[tuple[int, float, bool]]]:
    """The painted lines of one RGB frame, 4 m and more ahead on the bird's-eye grid: runs of paint
    (``MARKING_LUMA`` brighter than the asphalt ahead, at most ``CENTRE_PAINT_MAX_M`` wide).
    Returns, per bird's-eye row, the lateral position (m, + right of the camera) of the centre
    line, the run nearest the car's column with asphalt on both sides (over 0.3 to 1.0 m out),
    NaN where none is in view; and the edge lines, runs with asphalt on the side towards the car
    only, as (row, lateral m, on the right)."""
    map_x, map_y, lateral = grid
    bev = cv2.remap(image.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=(-1e3,) * 3)
    seen = bev[..., 0] > -1.0
    mid = len(lateral) // 2
    near_seen = seen[:, mid - 10:mid + 11]
    ref = np.median(bev[:, mid - 10:mid + 11][near_seen], axis=0) if near_seen.any() else np.zeros(3, np.float32)
    luma = bev @ np.float32([0.299, 0.587, 0.114])
    bright = seen & (luma > float(ref @ np.float32([0.299, 0.587, 0.114])) + MARKING_LUMA)
    d = np.linalg.norm(bev - ref, axis=-1)
    threshold = max(MIN_THRESHOLD, 2.5 * float(np.median(d[:, mid - 10:mid + 11][near_seen]))) if near_seen.any() \
        else MIN_THRESHOLD
    asphalt = np.pad(np.cumsum(seen & (d < threshold), axis=1), ((0, 0), (1, 0)))  # asphalt cells left of each column
    steps = np.diff(np.pad(bright.view(np.int8), ((0, 0), (1, 1))), axis=1)
    rows, starts = np.nonzero(steps == 1)
    ends = np.nonzero(steps == -1)[1]  # row-major, so each run's end pairs with its start
    near_m, far_m, widest = (int(round(m / cell_m)) for m in (0.3, 1.0, CENTRE_PAINT_MAX_M))
    ok = (ends - starts <= widest) & (starts - far_m >= 0) & (ends + far_m <= asphalt.shape[1] - 1)
    rows, starts, ends = rows[ok], starts[ok], ends[ok]
    left = (asphalt[rows, starts - near_m] - asphalt[rows, starts - far_m]) / (far_m - near_m)
    right = (asphalt[rows, ends + far_m] - asphalt[rows, ends + near_m]) / (far_m - near_m)
    x = lateral[(starts + ends - 1) // 2]
    centre = np.full(len(bev), np.nan)
    both = (left > 0.7) & (right > 0.7)
    for r, v in sorted(zip(rows[both], x[both]), key=lambda t: -abs(t[1])):  # the nearest is written last
        centre[r] = v
    inner_left, inner_right = (left > 0.7) & (right < 0.3), (right > 0.7) & (left < 0.3)
    edges = [(int(r), float(v), True) for r, v in zip(rows[inner_left], x[inner_left]) if v > 0] + \
            [(int(r), float(v), False) for r, v in zip(rows[inner_right], x[inner_right]) if v < 0]
    return centre, edges


def centre_paint(image: np.ndarray, grid, cell_m: float = 0.1) -> np.ndarray:
    """Per bird's-eye row, the lateral position (m, + right of the camera) of the road's painted
    centre line in one RGB frame (paint_lines), NaN where none is in view."""
    return paint_lines(image, grid, cell_m)[0]


def measure_paint_half_width(logs, geometry: CameraGeometry, frames: int = 400) -> float:
    """The half-width (m) of a road with a painted centre line, from the centre images of
    recordings: per bird's-eye row 4 to 10 m ahead, the distance across from the centre line to
    the nearest edge line past 1.5 m on each side (paint_lines), the median over rows and
    `frames` of the frames driven straight."""
    from models.preprocess import read_image
    from recordings.logs.driving_log import read_driving_log

    rows = [f for log in logs for f in read_driving_log(log).frames if abs(f.steering) <= STRAIGHT_STEER]
    if not rows:
        raise ValueError("no frame driven straight")
    grid = ground_grid(geometry, (4.0, 10.0), side_m=7.0)
    widths = []
    for i in np.linspace(0, len(rows) - 1, min(frames, len(rows))).astype(int):
        centre, edges = paint_lines(read_image(rows[i].center), grid)
        for side in (True, False):
            nearest: dict[int, float] = {}
            for r, x, right in edges:
                w = abs(x - centre[r]) if right == side and math.isfinite(centre[r]) else 0.0
                if w > 1.5 and w < nearest.get(r, math.inf):
                    nearest[r] = w
            widths += nearest.values()
    if not widths:
        raise ValueError("no centre and edge lines were found together in any frame")
    return float(np.median(widths))


def paint_centre_offsets(frames, path: RecordedPath, geometry: CameraGeometry, half_width_m: float | None = None,
                         fallback: np.ndarray | None = None, ahead_m: tuple[float, float] = (4.0, 7.0),
                         cell_m: float = 0.1) -> np.ndarray:
    """The human's offset from the road's painted centre line at each row (m, + left), measured
    in the images of the rows behind it (centre_paint 4 to 7 m ahead met with the path,
    _measured_offsets): a row's offset is the median of its measurements (at least
    ``MIN_MEASUREMENTS``), rows without them interpolated between the measured rows of their
    segment (a segment with none takes `fallback`, default the path's low-pass), then a running
    median over ``PAINT_MEDIAN_ROWS`` rows. With `half_width_m`, clipped to +-(half_width_m -
    ``HUMAN_CORRIDOR_M``): a misread line never puts the human nearer an edge than that. For a
    road with a centre line and two lanes, the Udacity jungle: the human's lane is found, not
    assumed. About 1 ms a row."""
    fallback = centre_offsets(path) if fallback is None else fallback
    measured = _measured_offsets(frames, path, geometry, centre_paint, ahead_m, cell_m)
    out = fallback.copy()
    for lo, hi in path.segments:
        seg = measured[lo:hi]
        rows = np.flatnonzero(np.isfinite(seg))
        if len(rows):
            out[lo:hi] = _running_median(np.interp(path.s[lo:hi], path.s[lo:hi][rows], seg[rows]), PAINT_MEDIAN_ROWS)
    if half_width_m is not None:
        limit = max(0.0, half_width_m - HUMAN_CORRIDOR_M)
        out = np.clip(out, -limit, limit)
    return out


def ground_grid(geometry: CameraGeometry, ahead_m: tuple[float, float] = (4.0, 16.0),
                side_m: float = 10.0, cell_m: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(map_x, map_y, lateral_m): cv2.remap maps of a bird's-eye grid on the ground plane (rows
    ahead, columns lateral, + right) to the camera's pixels, and each column's lateral position."""
    z = np.arange(ahead_m[0], ahead_m[1] + 1e-9, cell_m)
    x = np.arange(-side_m, side_m + 1e-9, cell_m)
    X, Z = np.meshgrid(x, z)
    world = np.stack([X, np.full_like(X, geometry.height_m), Z], axis=-1) @ geometry._pitch().T
    pix = world @ geometry.K().T
    return (pix[..., 0] / pix[..., 2]).astype(np.float32), (pix[..., 1] / pix[..., 2]).astype(np.float32), x


def paint(bright: np.ndarray, widest: int) -> np.ndarray:
    """The bright cells that are paint: runs along each grid row at most `widest` cells wide
    (edge and centre lines), not a bright verge (sand, kerbs, concrete)."""
    out = np.zeros_like(bright)
    for r in range(len(bright)):
        cols = np.flatnonzero(np.diff(np.concatenate([[0], bright[r].view(np.int8), [0]])))
        for a, b in zip(cols[::2], cols[1::2]):
            if b - a <= widest:
                out[r, a:b] = True
    return out


def road_edges(image: np.ndarray, grid, spread: float = 2.5, bridge_m: float = BRIDGE_M,
               cell_m: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Per bird's-eye row, the lateral positions (m, + right of the camera) of the road's left and
    right edges in one RGB frame: the ends of the run of road cells connected to the car's
    column. NaN where the car's column is not road or an edge is out of view."""
    map_x, map_y, lateral = grid
    bev = cv2.remap(image.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=(-1e3,) * 3)
    seen = bev[..., 0] > -1.0   # inside the image
    mid = len(lateral) // 2
    ref = np.median(bev[:, mid - 5:mid + 6].reshape(-1, 3), axis=0)
    luma = bev @ np.float32([0.299, 0.587, 0.114])
    bright = seen & (luma > float(ref @ np.float32([0.299, 0.587, 0.114])) + MARKING_LUMA)
    d = np.linalg.norm(bev - ref, axis=-1)
    threshold = max(MIN_THRESHOLD, spread * float(np.median(d[:, mid - 5:mid + 6][seen[:, mid - 5:mid + 6]])))
    road = (d < threshold) | paint(bright, max(1, int(round(PAINT_MAX_M / cell_m))))
    run = max(1, int(round(bridge_m / cell_m)))
    left, right = np.full(len(bev), np.nan), np.full(len(bev), np.nan)
    for r in np.flatnonzero(road[:, mid] & seen[:, mid]):
        ends = []
        for step in (1, -1):
            j, miss = mid, 0
            while 0 <= j + step < len(lateral) and miss < run and seen[r, j + step]:
                j += step
                miss = 0 if road[r, j] else miss + 1
            ends.append(lateral[j - step * miss] if miss >= run else np.nan)  # NaN: the edge is out of view
        right[r], left[r] = ends
    return left, right


def road_extent(image: np.ndarray, grid, cell_m: float = 0.1) -> np.ndarray:
    """Per bird's-eye row, the road's width (m) measured across the road, from one RGB frame: the
    distance between its edges (road_edges) times the cosine of the road's direction (the slope
    of the edges' midpoints over the rows). NaN where an edge is not found."""
    left, right = road_edges(image, grid, cell_m=cell_m)
    ok = np.isfinite(left) & np.isfinite(right)
    if ok.sum() < 3:
        return np.full(len(left), np.nan)
    z = np.arange(len(left)) * cell_m
    slope = np.polyfit(z[ok], 0.5 * (left[ok] + right[ok]), 1)[0]
    return (right - left) * math.cos(math.atan(slope))


def measure_half_width(logs, geometry: CameraGeometry, frames: int = 120) -> float:
    """The road's half-width (m) from the centre images of recordings: `frames` of the frames
    driven straight (all frames where fewer than 20 are)."""
    from models.preprocess import read_image
    from recordings.logs.driving_log import read_driving_log

    every = [f for log in logs for f in read_driving_log(log).frames]
    rows = [f for f in every if abs(f.steering) <= STRAIGHT_STEER]
    rows = rows if len(rows) >= 20 else every  # a short drive in a bend: all of it
    grid = ground_grid(geometry)
    pick = np.linspace(0, len(rows) - 1, min(frames, len(rows))).astype(int)
    extents = np.concatenate([road_extent(read_image(rows[i].center), grid) for i in pick])
    extents = extents[np.isfinite(extents)]
    if not len(extents):
        raise ValueError("the road's edges were not found in any frame")
    return float(np.median(extents)) / 2.0


def main(argv=None) -> None:
    """python -m recordings.worlds.recorded.road LOG_DIR... [--renderer]: the road's half-width."""
    import argparse
    import json

    from recordings.logs.camera import RENDERER_CAMERA, UDACITY_CAMERA

    p = argparse.ArgumentParser(prog="python -m recordings.worlds.recorded.road", description=main.__doc__)
    p.add_argument("logs", nargs="+")
    p.add_argument("--renderer", action="store_true", help="bidil-sim's camera geometry instead of the Udacity one")
    a = p.parse_args(argv)
    g = RENDERER_CAMERA if a.renderer else UDACITY_CAMERA
    print(json.dumps({"half_width_m": round(measure_half_width(a.logs, g), 3), "geometry": g.to_dict()}))


if __name__ == "__main__":
    main()
