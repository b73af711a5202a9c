"""Read and write Udacity ``driving_log.csv`` recordings (the simulator's training-mode format).

A recording is a folder with ``driving_log.csv`` and ``IMG/``. Rows are
``center,left,right,steering,throttle,brake,speed``: steering normalised [-1, 1], throttle and
brake 0..1, speed in mph. Real logs come with or without a header, with ``,`` or ``, ``
between fields, with the recording machine's absolute Windows, Linux or macOS paths (spaces
included) or relative ones, and with C#'s float format (``7.843922E-05``). Images are always
found by file name under ``IMG/`` beside the CSV, never by the stored path.

The simulator writes its numbers in the recording machine's locale, so a log from a German or
French machine has decimal commas: ``..., -0,08581576, 0,1286689, 0, 12,1822``. With ``, ``
between fields that is unambiguous. With ``,`` between fields each row is resolved from what C#
can write (see ``parse_numbers``); a row that stays ambiguous is refused, naming its line.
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
    decimal_mark: str = "."  # ".", "," (a comma-decimal locale) or "mixed" (rows of both)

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


_INT = re.compile(r"-?(0|[1-9]\d*)")                 # C#: no leading zeros but "0"
_FRACTION = re.compile(r"\d*[1-9]|\d+E[+-]\d+")      # C#: no trailing zeros, but 7,90E-05 is seen
_INT_E = re.compile(r"-?[1-9]E[+-]\d+")               # 1E-05
_MANTISSA_INT = re.compile(r"-?[1-9]")                 # the 7 of 7,843922E-05
_EXACT = (re.compile(r"-?\d+(E[+-]?\d+)?"), re.compile(r"-?\d+,\d+(E[+-]?\d+)?"))  # one or two pieces
# the value ranges of steering, throttle, brake and speed (mph; the simulator tops out near 30.2)
RANGES = ((-1.0, 1.0), (0.0, 1.0), (0.0, 1.0), (0.0, 31.0))


def _comma_value(tokens: list[str]) -> float | None:
    """The number C# writes as these comma-separated pieces in a comma-decimal locale
    (``["-0", "0858"]`` -> -0.0858, ``["12"]`` -> 12.0), or None where C# cannot write them."""
    if len(tokens) == 1:
        t = tokens[0]
        return float(t) if _INT.fullmatch(t) or _INT_E.fullmatch(t) else None
    whole, frac = tokens
    if not _INT.fullmatch(whole) or not _FRACTION.fullmatch(frac):
        return None
    if "E" in frac and not _MANTISSA_INT.fullmatch(whole):
        return None
    return float(f"{whole}.{frac}")


def _splits(tokens: list[str], fields: int, boundary: list[bool]):
    """Every way to group tokens into `fields` numbers of one or two tokens; boundary[i] forces
    a field to start at token i."""
    if fields == 0:
        if not tokens:
            yield []
        return
    for take in (1, 2):
        if len(tokens) < take or (take == 2 and boundary[1]):
            continue
        for rest in _splits(tokens[take:], fields - 1, boundary[take:]):
            yield [tokens[:take], *rest]


def parse_numbers(tokens: list[str]) -> tuple[tuple[float, float, float, float], str]:
    """Steering, throttle, brake and speed from the comma-split fields after the three paths,
    and the row's decimal mark ("." or ","; "" where the row has no fraction).

    Each token keeps its leading white space: a token after ``, `` starts a field. Four tokens
    are read as they are (dot decimals or integers). More tokens are a comma-decimal row: where
    every field boundary is marked by ``, `` it is read exactly; otherwise every grouping of the
    tokens is tried against what C# writes (``0`` for zero, no other leading zero, no trailing
    zero in a fraction, E-notation such as ``7,843922E-05``) and the value ranges in RANGES.
    Exactly one grouping must survive. Raises ValueError with the reason."""
    stripped = [t.strip() for t in tokens]
    if len(tokens) == 4:
        values = tuple(float(t) for t in stripped)  # ValueError: not numbers
        return values, "." if any("." in t for t in stripped) else ""
    if len(tokens) < 4:
        raise ValueError(f"expected 4 numbers after the paths, got {len(tokens)}")
    if any("." in t for t in stripped):
        raise ValueError(f"expected 4 numbers after the paths, got {len(tokens)} fields with decimal points")
    if len(tokens) > 8:
        raise ValueError(f"expected 4 numbers after the paths, got {len(tokens)} comma-separated parts")
    boundary = [True] + [t[:1].isspace() for t in tokens[1:]]
    if tokens[0][:1].isspace() and sum(boundary[1:]) == 3:  # ", " between every field: exact
        groups = [stripped[i:j] for i, j in zip(*_group_edges(boundary))]
        if any(len(g) > 2 or not _EXACT[len(g) - 1].fullmatch(",".join(g)) for g in groups):
            raise ValueError(f"not numbers with a decimal comma: {stripped}")
        return tuple(float(",".join(g).replace(",", ".")) for g in groups), ","
    candidates = []
    for groups in _splits(stripped, 4, boundary):
        values = tuple(_comma_value(g) for g in groups)
        if None not in values and all(lo <= v <= hi for v, (lo, hi) in zip(values, RANGES)):
            candidates.append(values)
    if not candidates:
        raise ValueError(f"no reading of {','.join(stripped)} as steering, throttle, brake and speed "
                         "with decimal commas fits their ranges")
    if len(candidates) > 1:
        readings = "; ".join(" ".join(f"{v:g}" for v in c) for c in candidates)
        raise ValueError(f"ambiguous decimal commas in {','.join(stripped)}: it reads as {readings} "
                         "(steering throttle brake speed)")
    return candidates[0], ","


def _group_edges(boundary: list[bool]) -> tuple[list[int], list[int]]:
    starts = [i for i, b in enumerate(boundary) if b]
    return starts, starts[1:] + [len(boundary)]


def _csv_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    return p / CSV_NAME if p.is_dir() else p


def read_driving_log(path: str | os.PathLike) -> DrivingLog:
    """Read a recording folder (or its CSV). Rows whose centre image is missing are dropped,
    counted in ``missing`` and reported in one warning. A malformed row raises
    DrivingLogError naming its line: a row that does not resolve to three paths and four numbers
    is never truncated or guessed. Comma-decimal rows are read as ``parse_numbers`` says, row by
    row (a file may mix locales); the log's decimal mark is in ``decimal_mark`` and logged once."""
    csv_path = _csv_path(path)
    if not csv_path.is_file():
        raise DrivingLogError(f"{path}: no {CSV_NAME} there")
    img_dir = csv_path.parent / "IMG"
    frames, missing, header, marks = [], [], False, set()
    with open(csv_path, newline="", encoding="utf-8-sig") as f:
        for line_no, raw in enumerate(csv.reader(f), start=1):
            row = [c.strip() for c in raw]
            if not any(row):
                continue  # blank line
            if line_no == 1 and [c.lower() for c in row[:3]] == HEADER[:3]:
                header = True
                continue
            if len(row) < 7:
                raise DrivingLogError(f"{csv_path}:{line_no}: expected 7 fields, got {len(row)}")
            try:
                (steering, throttle, brake, speed), mark = parse_numbers(raw[3:])
            except ValueError as e:
                raise DrivingLogError(f"{csv_path}:{line_no}: steering, throttle, brake and speed must be numbers: "
                                      f"{e}") from None
            marks.add(mark)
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
    marks.discard("")
    decimal_mark = "mixed" if len(marks) == 2 else (marks.pop() if marks else ".")
    if decimal_mark != ".":
        log.warning("%s: %s decimal commas (recorded on a comma-decimal locale)", csv_path,
                 "every row has" if decimal_mark == "," else "some rows have")
    return DrivingLog(csv_path.parent, frames, missing, header, decimal_mark)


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
