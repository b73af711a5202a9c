"""The Udacity simulator's cameras as a recording has them: a pinhole model of the centre camera
and its two side cameras, and the views a camera moved on the ground would see (homographies).

A pinhole camera of focal length ``focal_px`` (principal point at the image centre, or at row
``principal_row``), ``height_m`` above flat ground, pitched down so that the horizon is at image
row ``horizon_row``; the left and right cameras sit ``side_offset_m`` to either side, parallel to
the centre one. Camera coordinates: x right, y down, z forward. A virtual camera moved
``offset_m`` to the left of the recorded one, ``forward_m`` ahead, and turned ``heading_rad`` to
the left (counter-clockwise seen from above) sees

- below the horizon, the ground plane: ``H = K R (I - t n^T / h) K^-1``;
- above it, everything as infinitely far away: ``H = K R K^-1`` (rotation only, exact for any
  scene).

(t the camera's displacement, n the ground normal, both in camera coordinates; R the turn.)
The calibration of these numbers from recordings is recordings.worlds.recorded.geometry; the
recorded world and the recovery augmentation of training (models.recovery) warp with them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np

W, H = 320, 160
UNITY_FOCAL_PX = (H / 2) / math.tan(math.radians(30.0))  # Unity's default 60 degree vertical field of view


@dataclass(frozen=True)
class CameraGeometry:
    focal_px: float
    horizon_row: float
    height_m: float
    side_offset_m: float
    principal_row: float = H / 2
    hood_row: float = H      # the first image row of the car's own hood: the rows from here down show the car, not
                             # the scene, so a warp never moves them (they are no source, and stay in place)

    @property
    def pitch_rad(self) -> float:
        return math.atan2(self.principal_row - self.horizon_row, self.focal_px)

    def K(self) -> np.ndarray:
        return np.array([[self.focal_px, 0, W / 2], [0, self.focal_px, self.principal_row], [0, 0, 1.0]])

    def replace(self, **changes) -> "CameraGeometry":
        return CameraGeometry(**{**asdict(self), **changes})

    def _pitch(self) -> np.ndarray:
        """World (x right, y down, z forward) -> camera coordinates."""
        c, s = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    @functools.cached_property
    def _fixed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(pitch, K, K^-1, the ground normal in camera coordinates): what every homography shares."""
        p, K = self._pitch(), self.K()
        return p, K, np.linalg.inv(K), p @ np.array([0.0, 1.0, 0.0])

    def homographies(self, offset_m: float = 0.0, heading_rad: float = 0.0,
                     forward_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(ground, sky) homographies from the recorded camera's pixels to those of a camera
        moved offset_m to the left and forward_m ahead, turned heading_rad to the left."""
        p, K, K_inv, n = self._fixed
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        turn_left = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])  # the camera's forward axis towards -x
        KR = K @ (p @ turn_left.T @ p.T)
        t = p @ np.array([-offset_m, 0.0, forward_m])
        ground = KR @ (np.eye(3) - np.outer(t, n) / self.height_m) @ K_inv
        sky = KR @ K_inv
        return ground, sky

    def to_dict(self) -> dict:
        return {k: round(v, 4) for k, v in asdict(self).items()}


# Fitted on the two shared lake logs by `python -m recordings.experiments.calibration ../shared/data/udacity/lake_*`
# (focal length: Unity's default camera, not identifiable from these warps)
# The Udacity car's hood shows in the bottom rows of all three cameras (from about row 137 in the
# centre one, and in the corners of the side ones); below row 135, the preprocessing crop's edge.
UDACITY_CAMERA = CameraGeometry(focal_px=UNITY_FOCAL_PX, horizon_row=59.5, height_m=1.4375, side_offset_m=0.92,
                                hood_row=135.0)
# bidil-sim's renderer (recordings/worlds/synthetic/render.py): its recordings' known calibration
RENDERER_CAMERA = CameraGeometry(focal_px=260.0, horizon_row=62.0, height_m=1.3, side_offset_m=1.2, principal_row=62.0)


def rgba(image: np.ndarray, geometry: CameraGeometry | None = None, row0: int = 0) -> np.ndarray:
    """An RGB frame (or a band of one starting at frame row `row0`) with an alpha channel, for
    warp_rgba: 255 where the camera saw the scene, 0 on the car's hood (geometry.hood_row on)."""
    out = cv2.cvtColor(image, cv2.COLOR_RGB2RGBA)
    if geometry is not None and geometry.hood_row < row0 + len(image):
        out[max(0, int(geometry.hood_row) - row0):, :, 3] = 0
    return out


def warp_ground_box(image_rgba: np.ndarray, geometry: CameraGeometry, box: tuple[int, int, int, int],
                    offset_m: float = 0.0, heading_rad: float = 0.0, forward_m: float = 0.0,
                    source_row0: int = 0, sky: bool = False) -> np.ndarray:
    """The ground warp of warp_rgba for the pixels of box (row0, row1, col0, col1) only, from an
    image that holds the frame's rows from source_row0 on (a band of it); with sky=True the box's
    rows above the horizon as warp_rgba warps them (the turn alone)."""
    r0, r1, c0, c1 = box
    ground, sky_h = geometry.homographies(offset_m, heading_rad, forward_m)
    to_box = np.array([[1.0, 0, -c0], [0, 1.0, -r0], [0, 0, 1.0]])
    from_band = np.array([[1.0, 0, 0], [0, 1.0, source_row0], [0, 0, 1.0]])
    out = cv2.warpPerspective(image_rgba, to_box @ ground @ from_band, (c1 - c0, r1 - r0), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT)
    h = int(math.ceil(geometry.horizon_row))
    if sky and r0 < h:
        out[:h - r0] = cv2.warpPerspective(image_rgba, to_box @ sky_h @ from_band, (c1 - c0, min(h, r1) - r0),
                                           flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    return out


def warp_rgba(image_rgba: np.ndarray, geometry: CameraGeometry, offset_m: float = 0.0, heading_rad: float = 0.0,
              forward_m: float = 0.0, sky: bool = True) -> np.ndarray:
    """The RGBA view from the moved camera: alpha 255 where the source saw the pixel, 0 (black)
    outside its view (and above the horizon with sky=False: only the ground)."""
    ground, sky_h = geometry.homographies(offset_m, heading_rad, forward_m)
    h = int(math.ceil(geometry.horizon_row))
    out = cv2.warpPerspective(image_rgba, ground, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    if sky:
        out[:h] = cv2.warpPerspective(image_rgba, sky_h, (W, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    else:
        out[:h] = 0
    return out


def warp(image: np.ndarray, geometry: CameraGeometry, offset_m: float = 0.0, heading_rad: float = 0.0,
         forward_m: float = 0.0, sky: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The RGB view from the moved camera and a mask of the pixels it could fill (bool (H, W));
    pixels outside the mask are black. At zero motion the image comes back unchanged."""
    if offset_m == 0.0 and heading_rad == 0.0 and forward_m == 0.0:
        return image.copy(), np.ones(image.shape[:2], bool)
    out = warp_rgba(rgba(image, geometry), geometry, offset_m, heading_rad, forward_m, sky)
    valid = out[..., 3] == 255
    view = out[..., :3].copy()
    view[~valid] = 0
    return view, valid


def fill_unseen(image_rgba: np.ndarray) -> np.ndarray:
    """The one fill for pixels no camera saw: the RGB image of an RGBA warp (alpha 255 where
    seen), each unseen pixel the mean colour of the seen pixels of its row (of the whole image
    where a row has none), a flat band instead of the streaks of repeated edge pixels.
    In four channels, with OpenCV's masked operations: this runs once per recovery sample and
    per recorded-world frame, and numpy's strided three-channel copies cost more than the warp."""
    seen = cv2.compare(cv2.extractChannel(image_rgba, 3), 255, cv2.CMP_EQ)
    if cv2.countNonZero(seen) == seen.size:
        return cv2.cvtColor(image_rgba, cv2.COLOR_RGBA2RGB)
    image = cv2.bitwise_and(image_rgba, image_rgba, mask=seen)  # unseen pixels 0
    counts = cv2.reduce(seen, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0] // 255
    sums = cv2.reduce(image, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0]
    overall = sums.sum(axis=0) / max(1, counts.sum())
    means = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], overall).astype(np.uint8)
    rows = np.broadcast_to(means.view(np.uint32), image.shape[:2]).copy().view(np.uint8).reshape(image.shape)
    cv2.copyTo(rows, cv2.bitwise_not(seen), image)
    return cv2.cvtColor(image, cv2.COLOR_RGBA2RGB)
