"""The comma.ai research dataset: ``camera/NAME.h5`` frames with ``log/NAME.h5`` labels.

- ``camera/*.h5``: ``X`` of shape (N, 3, 160, 320), uint8 RGB, at 20 Hz.
- ``log/*.h5``: 100 Hz rows with ``cam1_ptr`` (the camera frame each row belongs to),
  ``steering_angle`` (degrees of the steering wheel) and ``speed`` (m/s).
- A frame's label is the FIRST log row that points at it.

Frames are read lazily from the h5 file (a real file is gigabytes), transposed to (H, W, 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

COMMA_HZ = 20.0
MPS_TO_MPH = 2.2369362920544


class CommaError(ValueError):
    """A comma.ai file pair that cannot be used; the message names the file."""


class HwcFrames:
    """Frames of an (N, 3, H, W) h5 dataset, indexed as (H, W, 3) arrays."""

    def __init__(self, dataset) -> None:
        self.dataset = dataset

    def __len__(self) -> int:
        return self.dataset.shape[0]

    def __getitem__(self, index):
        a = self.dataset[index]
        return np.moveaxis(a, -3, -1)


@dataclass
class CommaLog:
    camera: Path
    frames: HwcFrames              # (H, W, 3) uint8 RGB per index
    labelled: np.ndarray           # indices of frames that some log row points at
    steering_deg: np.ndarray       # per labelled frame
    speed_mph: np.ndarray          # per labelled frame
    t: np.ndarray                  # seconds, frame index / 20 Hz


def log_path_for(camera_h5: Path) -> Path:
    """``.../camera/NAME.h5`` -> ``.../log/NAME.h5``."""
    return camera_h5.parent.parent / "log" / camera_h5.name


def read_comma(camera_h5: str | Path) -> CommaLog:
    """Open one comma.ai segment (camera file; its log is found beside it)."""
    camera_h5 = Path(camera_h5)
    log_h5 = log_path_for(camera_h5)
    for p in (camera_h5, log_h5):
        if not p.is_file():
            raise CommaError(f"{p}: no such file")
    try:
        cam = h5py.File(camera_h5, "r")
        with h5py.File(log_h5, "r") as lg:
            ptr = np.asarray(lg["cam1_ptr"]).astype(np.int64)
            angle = np.asarray(lg["steering_angle"], dtype=np.float64)
            speed = np.asarray(lg["speed"], dtype=np.float64)
    except (OSError, KeyError) as e:
        raise CommaError(f"{camera_h5}: not a comma.ai camera/log pair ({e})") from None
    if "X" not in cam or cam["X"].ndim != 4 or cam["X"].shape[1] != 3:
        raise CommaError(f"{camera_h5}: expected X of shape (N, 3, H, W)")
    n = cam["X"].shape[0]
    frames, first = np.unique(ptr, return_index=True)  # np.unique keeps the first occurrence
    keep = (frames >= 0) & (frames < n)
    frames, first = frames[keep], first[keep]
    return CommaLog(camera_h5, HwcFrames(cam["X"]), frames, angle[first], speed[first] * MPS_TO_MPH,
                    frames / COMMA_HZ)


def write_comma(root: str | Path, name: str, frames: np.ndarray, steering_deg: np.ndarray,
                speed_mps: np.ndarray) -> Path:
    """Write a (small) comma.ai-format pair: frames (N, 3, H, W) uint8 with per-frame labels,
    spread over 5 log rows per frame at 100 Hz. For tests and synthetic data."""
    root = Path(root)
    (root / "camera").mkdir(parents=True, exist_ok=True)
    (root / "log").mkdir(parents=True, exist_ok=True)
    with h5py.File(root / "camera" / f"{name}.h5", "w") as f:
        f.create_dataset("X", data=frames, dtype=np.uint8)
    rows = np.repeat(np.arange(len(frames)), 5)
    with h5py.File(root / "log" / f"{name}.h5", "w") as f:
        f.create_dataset("cam1_ptr", data=rows.astype(np.float64))
        f.create_dataset("steering_angle", data=np.repeat(steering_deg, 5) + np.tile([0, 1, 2, 3, 4], len(frames)))
        f.create_dataset("speed", data=np.repeat(speed_mps, 5))
    return root / "camera" / f"{name}.h5"
