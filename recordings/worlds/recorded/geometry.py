"""The calibration of the Udacity simulator's camera geometry (recordings.logs.camera) from the
recordings themselves.

The camera model and its warps are recordings.logs.camera (training warps with them too).

Calibration: warping the centre image by ``side_offset_m`` to either side must reproduce the left
and right images on the road (that fixes the horizon and offset / height); warping a frame
forward by the distance the recorded speed covers until the next frame must reproduce the next
frame (that fixes focal length x height, so the scale). On flat ground a camera's translation
moves pixels by amounts that depend on the focal length only through focal x height, so the
focal length itself is not identifiable from these warps: it is Unity's default camera (60
degree vertical field of view, 138.6 px at 160 rows), which the simulator uses. Errors are mean
absolute differences in grey levels over the road rows, raw and after a 2 px Gaussian blur (the
asphalt's fine texture is noise that differs between the cameras, which no warp can align; the
blurred error is what calibration minimises).
"""

from __future__ import annotations

import cv2
import numpy as np

from recordings.logs.camera import H, UDACITY_CAMERA, W, CameraGeometry, warp

ROAD_ROWS = (8, 130)  # the road region: from this many rows below the horizon to this row (above the hood)
CALIBRATION_BLUR_PX = 2.0


def road_mask(geometry: CameraGeometry) -> np.ndarray:
    m = np.zeros((H, W), bool)
    m[int(geometry.horizon_row) + ROAD_ROWS[0]:ROAD_ROWS[1]] = True
    return m


def grey(image: np.ndarray, blur_px: float = 0.0) -> np.ndarray:
    g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    return cv2.GaussianBlur(g, (0, 0), blur_px) if blur_px > 0 else g


def photometric_error(warped: np.ndarray, valid: np.ndarray, target: np.ndarray, geometry: CameraGeometry,
                      blur_px: float = 0.0) -> float:
    """Mean |grey difference| (0..255) over the road rows where the warp had pixels."""
    m = valid & road_mask(geometry)
    return float(np.abs(grey(warped, blur_px) - grey(target, blur_px))[m].mean()) if m.any() else 255.0


def side_error(pairs, geometry: CameraGeometry, blur_px: float = CALIBRATION_BLUR_PX, warped: bool = True) -> float:
    """Mean error of centre images warped to the left and right cameras (or not warped at all).
    pairs: (centre, left, right)."""
    errs = []
    for centre, left, right in pairs:
        for target, sign in ((left, 1.0), (right, -1.0)):
            view = warp(centre, geometry, sign * geometry.side_offset_m) if warped else (centre, np.ones((H, W), bool))
            errs.append(photometric_error(*view, target, geometry, blur_px))
    return float(np.mean(errs))


def forward_error(steps, geometry: CameraGeometry, blur_px: float = CALIBRATION_BLUR_PX, warped: bool = True) -> float:
    """Mean error of frames warped forward by the distance driven to the next frame (or not).
    steps: (frame, next frame, metres driven between them)."""
    return float(np.mean([photometric_error(*(warp(a, geometry, forward_m=dz) if warped else (a, np.ones((H, W), bool))),
                                            b, geometry, blur_px) for a, b, dz in steps]))


def _line_search(f, x: float, step: float, lo: float, hi: float, rounds: int = 4) -> float:
    for _ in range(rounds):
        grid = np.clip(x + step * np.arange(-6, 7), lo, hi)
        x = float(grid[int(np.argmin([f(g) for g in grid]))])
        step /= 4
    return x


def calibrate(pairs, steps, start: CameraGeometry = UDACITY_CAMERA) -> CameraGeometry:
    """Fit the horizon and side offset / height on the side-camera pairs (a grid, then a finer
    grid around its best: the error surface has local minima), then the height (the scale) on the
    forward steps; the focal length and principal row stay those of `start`."""
    # only offset / height changes the side warp: fit it at height 1
    g = start.replace(height_m=1.0)

    def best(horizons, ratios):
        scores = [(side_error(pairs, g.replace(horizon_row=float(h), side_offset_m=float(r))), h, r)
                  for h in horizons for r in ratios]
        return min(scores)[1:]

    h0, r0 = best(np.arange(g.principal_row - 40, g.principal_row + 11, 2.0), np.arange(0.2, 3.01, 0.1))
    h1, r1 = best(h0 + np.arange(-1.5, 1.6, 0.5), r0 + np.arange(-0.08, 0.081, 0.02))
    g = g.replace(horizon_row=float(h1), side_offset_m=float(r1))
    height = _line_search(lambda v: forward_error(steps, g.replace(height_m=v, side_offset_m=r1 * v)),
                          start.height_m, 0.25, 0.2, 5.0)
    return g.replace(height_m=height, side_offset_m=float(r1) * height)


def calibration_data(logs, frames: int = 24, max_steer: float = 0.02):
    """(pairs, steps) for calibrate from recordings with three cameras: `frames` centre/left/right
    triples spread over the logs, and consecutive frames driven straight (|steering| <= max_steer
    on both) with the metres driven between them (recorded speed x time)."""
    from models.preprocess import read_image as rgb
    from recordings.logs.driving_log import read_driving_log

    rows = [f for log in logs for f in read_driving_log(log).frames if f.left and f.right]
    if not rows:
        raise ValueError("calibration needs recordings with left and right camera images")
    pick = np.linspace(0, len(rows) - 1, frames).astype(int)
    pairs = [(rgb(rows[i].center), rgb(rows[i].left), rgb(rows[i].right)) for i in pick]
    steps = []
    for a, b in zip(rows, rows[1:]):
        if a.timestamp_s is None or b.timestamp_s is None:
            continue
        dt = b.timestamp_s - a.timestamp_s
        if 0 < dt < 0.2 and abs(a.steering) <= max_steer and abs(b.steering) <= max_steer and a.speed_mph > 5:
            steps.append((a, b, a.speed_mph * 0.44704 * dt))
    step_pick = np.linspace(0, len(steps) - 1, min(frames, len(steps))).astype(int) if steps else []
    steps = [(rgb(steps[i][0].center), rgb(steps[i][1].center), steps[i][2]) for i in step_pick]
    return pairs, steps


def orb_homography_error(pairs, geometry: CameraGeometry) -> tuple[float, float]:
    """The baseline: a free homography per pair from ORB matches on the road rows (RANSAC),
    scored on the same mask: (raw, blurred) mean error."""
    orb = cv2.ORB_create(1500)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    mask = road_mask(geometry).astype(np.uint8) * 255
    raw, blurred = [], []
    for centre, left, right in pairs:
        for target in (left, right):
            ka, da = orb.detectAndCompute(cv2.cvtColor(centre, cv2.COLOR_RGB2GRAY), mask)
            kb, db = orb.detectAndCompute(cv2.cvtColor(target, cv2.COLOR_RGB2GRAY), mask)
            hom = None
            if da is not None and db is not None:
                m = matcher.match(da, db)
                if len(m) >= 8:
                    src = np.float32([ka[x.queryIdx].pt for x in m])
                    dst = np.float32([kb[x.trainIdx].pt for x in m])
                    hom, _ = cv2.findHomography(src, dst, cv2.RANSAC, 3.0)
            hom = np.eye(3) if hom is None else hom
            view = cv2.warpPerspective(centre, hom, (W, H), borderMode=cv2.BORDER_REPLICATE)
            valid = cv2.warpPerspective(np.full((H, W), 255, np.uint8), hom, (W, H)) > 0
            raw.append(photometric_error(view, valid, target, geometry))
            blurred.append(photometric_error(view, valid, target, geometry, CALIBRATION_BLUR_PX))
    return float(np.mean(raw)), float(np.mean(blurred))


def calibration_errors(pairs, steps, geometry: CameraGeometry) -> dict:
    """Side and forward photometric errors, raw and blurred, warped and unwarped."""
    out = {"side_pairs": len(pairs), "forward_steps": len(steps)}
    for blur, tag in ((0.0, "raw"), (CALIBRATION_BLUR_PX, "blurred")):
        for warped in (False, True):
            name = "warped" if warped else "unwarped"
            out[f"side_{tag}_{name}"] = round(side_error(pairs, geometry, blur, warped), 2)
            out[f"forward_{tag}_{name}"] = round(forward_error(steps, geometry, blur, warped), 2)
    return out

