"""Read and write Udacity ``driving_log.csv`` recordings (the simulator's training-mode format).

A recording is a folder with ``driving_log.csv`` and ``IMG/``. Rows are
``center,left,right,steering,throttle,brake,speed``: steering normalised [-1, 1], throttle and
brake 0..1, speed in mph. Real logs come with or without a header, with ``,`` or ``, ``
between fields, with the recording machine's absolute Windows, Linux or macOS paths (spaces
included) or relative ones, and with C#'s float format (``7.843922E-05``). Images are always
found by file name under ``IMG/`` beside the CSV, never by the stored path.
"""

from __future__ import annotations

import csv
import logging
import os
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

log = logging.getLogger(__name__)

CSV_NAME = "driving_log.csv"
HEADER = ["center", "left", "right", "steering", "throttle", "brake", "speed"]
_STAMP = re.compile(r"(\d{4})_(\d{2})_(\d{2})_(\d{2})_(\d{2})_(\d{2})_(\d{3})")


class DrivingLogError(ValueError):
    """A recording that cannot be read or written; the message names the file and line."""


@dataclass(frozen=True)
class Frame:
    """One row. Paths are resolved under IMG/ (None where the row names no such camera).
    timestamp_s: seconds since the epoch from the centre image's name (UTC), or None."""

    center: Path
    left: Path | None
    right: Path | None
    steering: float
    throttle: float
    brake: float
    speed_mph: float
    timestamp_s: float | None
    line: int


@dataclass
class DrivingLog:
    """The frames of a recording, in file order, and the rows dropped for missing images."""

    root: Path
    frames: list[Frame]
    missing: list[str] = field(default_factory=list)  # image names of dropped rows
    header: bool = False

    def __len__(self) -> int:
        return len(self.frames)


def image_name(stored_path: str) -> str:
    """The file name of a stored path from any OS: ``C:\\a b\\IMG\\x.jpg`` -> ``x.jpg``."""
    return re.split(r"[\\/]", stored_path.strip())[-1]


def timestamp_from_name(name: str) -> float | None:
    """``center_2016_12_01_13_30_48_287.jpg`` -> seconds since the epoch (UTC), or None."""
    m = _STAMP.search(name)
    if not m:
        return None
    y, mo, d, h, mi, s, ms = map(int, m.groups())
    try:
        return datetime(y, mo, d, h, mi, s, ms * 1000, tzinfo=timezone.utc).timestamp()
    except ValueError:
        return None


def _csv_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    return p / CSV_NAME if p.is_dir() else p


def read_driving_log(path: str | os.PathLike) -> DrivingLog:
    """Read a recording folder (or its CSV). Rows whose centre image is missing are dropped,
    counted in ``missing`` and reported in one warning. A malformed row raises
    DrivingLogError naming its line."""
    csv_path = _csv_path(path)
    if not csv_path.is_file():
        raise DrivingLogError(f"{path}: no {CSV_NAME} there")
    img_dir = csv_path.parent / "IMG"
    frames, missing, header = [], [], False
    with open(csv_path, newline="", encoding="utf-8-sig") as f:
        for line_no, row in enumerate(csv.reader(f, skipinitialspace=True), start=1):
            row = [c.strip() for c in row]
            if not any(row):
                continue  # blank line
            if line_no == 1 and [c.lower() for c in row[:3]] == HEADER[:3]:
                header = True
                continue
            if len(row) < 7:
                raise DrivingLogError(f"{csv_path}:{line_no}: expected 7 fields, got {len(row)}")
            try:
                steering, throttle, brake, speed = (float(c) for c in row[3:7])
            except ValueError:
                raise DrivingLogError(f"{csv_path}:{line_no}: steering, throttle, brake and speed must be numbers, "
                                      f"got {row[3:7]}") from None
            if not row[0]:
                raise DrivingLogError(f"{csv_path}:{line_no}: no centre image")
            cams = [img_dir / image_name(c) if c else None for c in row[:3]]
            if not cams[0].is_file():
                missing.append(cams[0].name)
                continue
            frames.append(Frame(cams[0], *(c if c and c.is_file() else None for c in cams[1:]),
                                steering, throttle, brake, speed, timestamp_from_name(cams[0].name), line_no))
    if missing:
        log.warning("%s: %d rows name images missing from %s (first: %s)", csv_path, len(missing), img_dir,
                    ", ".join(missing[:3]))
    return DrivingLog(csv_path.parent, frames, missing, header)


class DrivingLogWriter:
    """Append frames to a recording as the simulator writes it: ``IMG/center_<stamp>.jpg`` plus
    a CSV row, image first (written to a temporary name, then renamed), then the whole row in one
    write, flushed. A process killed at any moment leaves only whole rows whose images exist.

    An existing folder is never wiped: one holding a driving_log.csv is added to
    (``appended_to`` says how many rows it had); any other non-empty folder is refused.
    """

    def __init__(self, root: str | os.PathLike, fsync: bool = False, absolute_paths: bool = True) -> None:
        self.root = Path(root)
        self.fsync = fsync
        self.absolute_paths = absolute_paths  # as the simulator writes; False: IMG/<name>
        csv_path = self.root / CSV_NAME
        if self.root.exists() and not self.root.is_dir():
            raise DrivingLogError(f"{self.root} exists and is not a folder")
        if self.root.is_dir() and any(self.root.iterdir()) and not csv_path.is_file():
            raise DrivingLogError(f"{self.root} is not empty and holds no {CSV_NAME}; refusing to write into it")
        self.appended_to = sum(1 for line in open(csv_path) if line.strip()) if csv_path.is_file() else None
        (self.root / "IMG").mkdir(parents=True, exist_ok=True)
        self._csv = open(csv_path, "a", encoding="utf-8", newline="")
        self._last_name = ""
        self.rows = 0

    def _name(self, when: datetime) -> str:
        name = "center_" + when.strftime("%Y_%m_%d_%H_%M_%S_") + f"{when.microsecond // 1000:03d}.jpg"
        while name <= self._last_name or (self.root / "IMG" / name).exists():  # same millisecond
            when = when.fromtimestamp(when.timestamp() + 0.001, tz=when.tzinfo)
            name = "center_" + when.strftime("%Y_%m_%d_%H_%M_%S_") + f"{when.microsecond // 1000:03d}.jpg"
        self._last_name = name
        return name

    def write(self, jpeg: bytes, steering: float, throttle: float, speed_mph: float, brake: float = 0.0,
              when: datetime | None = None, left: bytes | None = None, right: bytes | None = None) -> Path:
        """Store one frame (JPEG bytes as received; side cameras if given) and its row; returns
        the centre image's path."""
        when = when or datetime.now(timezone.utc)
        name = self._name(when)
        stored = []
        for cam, data in (("center", jpeg), ("left", left), ("right", right)):
            if data is None:
                stored.append("")
                continue
            path = self.root / "IMG" / name.replace("center_", f"{cam}_", 1)
            tmp = path.with_suffix(".part")
            with open(tmp, "wb") as f:
                f.write(data)
                if self.fsync:
                    os.fsync(f.fileno())
            os.replace(tmp, path)
            stored.append(str(path.resolve()) if self.absolute_paths else f"IMG/{path.name}")
        self._csv.write(f"{stored[0]},{stored[1]},{stored[2]},{steering:.6f},{throttle:.6f},{brake:.6f},"
                        f"{speed_mph:.6f}\n")
        self._csv.flush()
        if self.fsync:
            os.fsync(self._csv.fileno())
        self.rows += 1
        return self.root / "IMG" / name

    def close(self) -> None:
        self._csv.close()

    def __enter__(self) -> "DrivingLogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
