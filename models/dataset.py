"""Training and evaluation data: recordings -> segments without gaps -> (window, label, dt) samples.

Sources: Udacity recordings (folders with driving_log.csv) and comma.ai segments (``camera/*.h5``
with ``log/*.h5``). Udacity JPEGs are decoded once and cached on disk as .npy, memory-mapped
afterwards: only the band of rows that preprocessing and augmentation can reach (rows 55 to 139 of
160 for the Udacity crop 60:-25 and +-5 px of vertical shift), 53% of a frame. The cache is
written frame by frame, so decoding holds one frame in memory, not the recording: 41,578 rows x 3
cameras take 10.2 GB of disk and no more memory than the page cache lends. comma.ai frames are
read lazily from their h5 files.

Splits: the last ``val_frac`` of every recording is held out (no frame of it is trained on, and
neighbouring near-identical frames cannot leak across). A segment is a run of consecutive
frames with no gap (no recording pause); windows never cross a gap or a file boundary.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from models import augment, recovery
from models.perturb import NOISE_P, Perturbation
from models.policy import DT_RANGE_S
from models.preprocess import COMMA_RGB, UDACITY_YUV, is_udacity, preprocess, read_image
from recordings.logs.comma import read_comma
from recordings.logs.driving_log import CSV_NAME, read_driving_log
from recordings.logs.path import path_of
from recordings.logs.segments import gap_threshold_s, val_start

DEFAULT_COMMA_SCALE_DEG = 100.0  # comma.ai steering-wheel degrees per unit of normalised steering


CACHE_MAX_GB = 50.0  # the frame cache's default size cap ($BIDIL_CACHE_MAX_GB; 0: none)


def cache_dir() -> Path:
    base = os.environ.get("BIDIL_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "bidil-drive")
    return Path(base)


def cache_cap_bytes() -> float:
    """The frame cache's size cap in bytes, from $BIDIL_CACHE_MAX_GB (GB; 0 or less: no cap)."""
    text = os.environ.get("BIDIL_CACHE_MAX_GB", "").strip()
    try:
        gb = float(text) if text else CACHE_MAX_GB
    except ValueError:
        raise ValueError(f"BIDIL_CACHE_MAX_GB={text!r} is not a number of GB") from None
    return gb * 1e9 if gb > 0 else float("inf")


def prune_cache(keep: Path, cap_bytes: float) -> list[Path]:
    """Remove the least recently used decoded-frame files of the cache until they total at most
    `cap_bytes`, never `keep`. A file another process has open stays readable to it (Linux
    keeps an unlinked file's pages until it is closed); whoever needs it next decodes it again."""
    held = []
    for f in cache_dir().glob("frames-*.npy"):
        try:
            st = f.stat()
        except FileNotFoundError:  # another process pruned it
            continue
        held.append((st.st_mtime, st.st_size, f))
    total, removed = sum(size for _, size, _ in held), []
    for _, size, f in sorted(held):
        if total <= cap_bytes:
            break
        if f == keep:
            continue
        f.unlink(missing_ok=True)
        total -= size
        removed.append(f)
    if removed:
        print(f"frame cache: removed the {len(removed)} least recently used file(s) to stay within "
              f"{cap_bytes / 1e9:g} GB (BIDIL_CACHE_MAX_GB)", file=sys.stderr)
    return removed


class BandFrames:
    """Frames stored as a band of rows [lo, hi); item i is the whole (H, W, 3) frame with the rows
    outside the band zero (no crop or augmentation of this spec ever reads them)."""

    def __init__(self, band: np.ndarray, lo: int, height: int) -> None:
        self.band, self.lo, self.height = band, lo, height

    def __len__(self) -> int:
        return len(self.band)

    def __getitem__(self, i: int) -> np.ndarray:
        out = np.zeros((self.height, *self.band.shape[2:]), np.uint8)
        out[self.lo:self.lo + self.band.shape[1]] = self.band[i]
        return out


def band_rows(spec: dict) -> tuple[int, int]:
    """The rows of a frame that preprocessing `spec` can read after augmentation's vertical shift."""
    h = spec["frame_hw"][0]
    lo, hi = spec["rows"]
    margin = int(np.ceil(augment.SHIFT_Y))
    return max(0, lo - margin), min(h, (h + hi if hi <= 0 else hi) + margin)


def decode_all(paths: list[Path], desc: str, rows: tuple[int, int] | None = None) -> BandFrames:
    """Decode JPEGs into uint8 frames, keeping rows [lo, hi) (default all), cached on disk by file
    names, sizes, mtimes and the rows. Written one frame at a time: memory stays at one frame.
    After a new file the cache is pruned to $BIDIL_CACHE_MAX_GB, least recently used first."""
    key = hashlib.sha1(f"rows {rows}\n".encode())
    for p in paths:
        st = p.stat()
        key.update(f"{p.resolve()}|{st.st_size}|{st.st_mtime_ns}\n".encode())
    path = cache_dir() / f"frames-{key.hexdigest()[:20]}.npy"
    first = read_image(paths[0])
    height = first.shape[0]
    lo, hi = rows or (0, height)
    if not path.is_file():
        cap = cache_cap_bytes()  # a bad $BIDIL_CACHE_MAX_GB fails before the decoding
        shape = (len(paths), hi - lo, *first.shape[1:])
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            with open(tmp, "wb") as f:
                np.lib.format.write_array_header_1_0(f, {"descr": "|u1", "fortran_order": False, "shape": shape})
                for p in tqdm(paths, desc=desc, unit="img", leave=False):
                    f.write(np.ascontiguousarray(read_image(p)[lo:hi]).tobytes())
            os.replace(tmp, path)
        except OSError:  # a read-only cache: decode into memory
            band = np.stack([read_image(p)[lo:hi] for p in tqdm(paths, desc=desc, unit="img", leave=False)])
            return BandFrames(band, lo, height)
        frames = BandFrames(np.load(path, mmap_mode="r"), lo, height)  # open before any pruning
        prune_cache(path, cap)
        return frames
    try:
        os.utime(path)  # recently used: pruned last
    except OSError:
        pass
    return BandFrames(np.load(path, mmap_mode="r"), lo, height)


@dataclass
class Recording:
    """One log: per-row labels, and per-camera frames indexed by ``frame_index``."""

    name: str
    spec: dict
    cameras: dict            # camera name -> indexable frames, (H, W, 3) uint8 RGB each
    frame_index: np.ndarray  # row -> index into the camera arrays
    steering: np.ndarray     # normalised
    speed_mph: np.ndarray
    t: np.ndarray            # seconds
    steering_note: dict = field(default_factory=dict)
    weight: float = 1.0      # how often training draws each of its items, relative to other recordings'

    def __len__(self) -> int:
        return len(self.steering)


def load_udacity(path: Path, cameras: tuple[str, ...] = ("center",), spec: dict = UDACITY_YUV) -> Recording:
    log = read_driving_log(path)
    if not log.frames:
        raise ValueError(f"{path}: no usable frames")
    cams = {}
    for cam in cameras:
        files = [getattr(f, cam) for f in log.frames]
        if all(f is not None for f in files):
            cams[cam] = decode_all(files, f"decode {path.name}/{cam}", band_rows(spec))
    t = np.array([f.timestamp_s if f.timestamp_s is not None else i * 0.1 for i, f in enumerate(log.frames)])
    return Recording(path.name, spec, cams, np.arange(len(log.frames)),
                     np.array([f.steering for f in log.frames], np.float32),
                     np.array([f.speed_mph for f in log.frames], np.float32), t,
                     {"source": "udacity", "unit": "normalized", "degrees_at_1": 25.0})


def load_comma(camera_h5: Path, scale_deg: float = DEFAULT_COMMA_SCALE_DEG) -> Recording:
    c = read_comma(camera_h5)
    return Recording(camera_h5.stem, COMMA_RGB, {"center": c.frames}, c.labelled,
                     np.clip(c.steering_deg / scale_deg, -1, 1).astype(np.float32),
                     c.speed_mph.astype(np.float32), c.t,
                     {"source": "comma.ai", "unit": "normalized", "degrees_at_1": scale_deg,
                      "note": "steering-wheel degrees / degrees_at_1, clipped to [-1, 1]"})


def resolved(weights: dict[str, float]) -> dict[str, float]:
    """A path -> weight map keyed by absolute paths, so that a log named two ways is one log."""
    return {str(Path(k).resolve()): w for k, w in weights.items()}


def load_recordings(paths: list[str | Path], cameras=("center",), comma_scale_deg=DEFAULT_COMMA_SCALE_DEG,
                    weights: dict[str, float] | None = None, spec: dict = UDACITY_YUV):
    """Each path: a Udacity recording folder, a comma.ai camera .h5, or a comma.ai root (camera/).
    `weights`: path -> its recordings' draw weight (Recording.weight; default 1). `spec`: the
    Udacity recordings' preprocessing (models.preprocess.udacity_yuv: its crop)."""
    out = []
    weights = resolved(weights or {})
    for given in paths:
        p = Path(given)
        w = weights.get(str(p.resolve()), 1.0)
        if p.is_dir() and (p / CSV_NAME).is_file():
            got = [load_udacity(p, cameras, spec)]
        elif p.is_file() and p.suffix == ".h5":
            got = [load_comma(p, comma_scale_deg)]
        elif p.is_dir() and (p / "camera").is_dir():
            files = sorted((p / "camera").glob("*.h5"))
            if not files:
                raise ValueError(f"{p}: no camera/*.h5 files")
            got = [load_comma(f, comma_scale_deg) for f in files]
        else:
            raise ValueError(f"{p}: neither a Udacity recording (driving_log.csv) nor comma.ai data (camera/*.h5)")
        out += [dataclasses.replace(r, weight=w) for r in got]
    specs = {r.spec["name"] for r in out}
    if len(specs) > 1:
        raise ValueError(f"recordings need different preprocessing ({', '.join(sorted(specs))}); train them apart")
    return out


@dataclass(frozen=True)
class Segment:
    recording: Recording
    lo: int
    hi: int  # rows [lo, hi)

    def __len__(self) -> int:
        return self.hi - self.lo


def spans(t: np.ndarray, lo: int, hi: int) -> list[tuple[int, int]]:
    """Rows [lo, hi) of a recording with row times `t` (seconds), cut at every gap (a pause)."""
    if hi <= lo:
        return []
    limit = gap_threshold_s(t)
    cuts = [lo] + [i + 1 for i in range(lo, hi - 1) if t[i + 1] - t[i] > limit] + [hi]
    return [(a, b) for a, b in zip(cuts, cuts[1:]) if b > a]


def segments(rec: Recording, lo: int, hi: int) -> list[Segment]:
    """Rows [lo, hi) of `rec` cut at every gap (a pause of the recording)."""
    return [Segment(rec, a, b) for a, b in spans(rec.t, lo, hi)]


def split(recordings: list[Recording], val_frac: float) -> tuple[list[Segment], list[Segment]]:
    """(train, val): the last `val_frac` of every recording is validation."""
    train, val = [], []
    for r in recordings:
        cut = val_start(r, val_frac)
        train += segments(r, 0, cut)
        val += segments(r, cut, len(r))
    return train, val


def smooth_steering(steering: np.ndarray, t: np.ndarray, seconds: float) -> np.ndarray:
    """Steering labels (normalised) as a centred moving average over `seconds`, within each
    gap-free span of the row times `t` (keyboard labels are pulses; the car's path is their
    integral). The window shrinks at a span's ends. float32."""
    out = np.asarray(steering, np.float64).copy()
    if seconds <= 0 or len(out) < 2:
        return out.astype(np.float32)
    for a, b in spans(t, 0, len(out)):
        y = out[a:b].copy()
        dt = float(np.median(np.diff(t[a:b]))) if b - a > 1 else 0.1
        half = int(round(seconds / max(dt, 1e-3) / 2))
        c = np.concatenate([[0.0], np.cumsum(y)])
        i = np.arange(len(y))
        lo, hi = np.maximum(i - half, 0), np.minimum(i + half + 1, len(y))
        out[a:b] = (c[hi] - c[lo]) / (hi - lo)
    return out.astype(np.float32)


def smoothed(rec: Recording, seconds: float) -> Recording:
    """A copy of `rec` with its steering labels smoothed over `seconds` (smooth_steering).
    Training targets only: scoring stays on raw labels."""
    if seconds <= 0 or len(rec) < 2:
        return rec
    return dataclasses.replace(rec, steering=smooth_steering(rec.steering, rec.t, seconds))


def nominal_dt_s(recordings: list[Recording]) -> float:
    d = np.concatenate([np.diff(r.t) for r in recordings if len(r) > 1])
    d = d[d <= min(gap_threshold_s(r.t) for r in recordings)]
    return float(np.clip(np.median(d), *DT_RANGE_S)) if len(d) else 0.1


def elapsed_dt(t: np.ndarray, nominal_dt: float) -> np.ndarray:
    """Elapsed seconds per step of consecutive rows with times `t`, as the server feeds them:
    clamped to DT_RANGE_S, the first step the nominal frame period."""
    dt = np.clip(np.diff(t, prepend=np.nan), *DT_RANGE_S).astype(np.float32)
    dt[0] = nominal_dt
    return dt


class WindowDataset(torch.utils.data.Dataset):
    """Samples of `seq_len` consecutive frames (1 in frame mode) with labels and dt.

    Item: (frames (T, h, w, 3) uint8 0..255, steering (T,), dt (T,)). In "second" time unit dt
    is the real elapsed time clamped as the server clamps it, and the window's first step gets
    the nominal frame period (the server's first frame does too); in "frame" unit dt is 1.0.
    Augmentation is drawn once per window from (seed, epoch, index): reproducible, and fresh
    every epoch. With `recovery` (frame mode, Udacity recordings), an augmented sample is a view
    synthesised at a random offset and heading with its return-to-path label (models.recovery)
    instead of a side camera and a pixel shift; flip, shadow and brightness stay. recovery_mph:
    the speed (mph) at which that label returns to the path in its time (0: the row's recorded speed);
    recovery_heading_deg: the heading errors' range, +- degrees. With `noise`, a share NOISE_P of
    the windows (drawn likewise) has every frame perturbed by it (models.perturb), the labels clean.
    brightness_shift: the augmented windows' brightness also shifted by up to +- this fraction of
    full scale (models.augment.draw; 0: scaled only); colour_gain: each channel's gain drawn from
    U(1 - colour_gain, 1 + colour_gain) (0: none); cast_shadow: the share of the shadows cast (0: none).
    """

    def __init__(self, segs: list[Segment], seq_len: int = 1, stride: int | None = None,
                 time_unit: str = "frame", nominal_dt: float = 0.1, augment_p: float = 0.0, seed: int = 0,
                 recovery: bool = False, recovery_mph: float = 0.0,
                 recovery_heading_deg: float = recovery.HEADING_DEG, noise: Perturbation | None = None,
                 brightness_shift: float = 0.0, colour_gain: float = 0.0, cast_shadow: float = 0.0) -> None:
        if recovery and seq_len != 1:
            raise ValueError("recovery views are for frame mode (one frame per sample)")
        if recovery and not all(is_udacity(seg.recording.spec) for seg in segs):
            raise ValueError("recovery views need Udacity recordings (their camera geometry)")
        self.segs, self.seq_len, self.recovery = segs, seq_len, recovery
        self.return_mph, self.heading_deg = recovery_mph, recovery_heading_deg
        self.time_unit, self.nominal_dt = time_unit, nominal_dt
        self.augment_p, self.seed, self.epoch, self.noise = augment_p, seed, 0, noise
        self.brightness_shift, self.colour_gain, self.cast_shadow = brightness_shift, colour_gain, cast_shadow
        self._paths: dict[int, object] = {}
        stride = stride or seq_len
        self.windows = [(k, s) for k, seg in enumerate(segs) for s in range(seg.lo, seg.hi - seq_len + 1, stride)]

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.windows)

    def labels(self) -> np.ndarray:
        """Each item's label before augmentation: the steering at its window's last frame."""
        return np.array([self.segs[k].recording.steering[s + self.seq_len - 1] for k, s in self.windows], np.float64)

    def weights(self) -> np.ndarray:
        """Each item's draw weight: its recording's (Recording.weight)."""
        return np.array([self.segs[k].recording.weight for k, _ in self.windows], np.float64)

    def __getitem__(self, i: int):
        k, start = self.windows[i]
        rec = self.segs[k].recording
        rows = np.arange(start, start + self.seq_len)
        aug = augment.Augmentation()
        if self.augment_p > 0:
            rng = np.random.default_rng((self.seed, self.epoch, i))
            aug = augment.draw(rng, self.augment_p, tuple(rec.cameras), self.brightness_shift, self.colour_gain,
                               self.cast_shadow)
        if self.recovery and aug != augment.Augmentation():
            window, labels = self.recovery_sample(rec, start, rng)
            aug = dataclasses.replace(aug, camera="center", shift_x=0.0, shift_y=0.0)
        else:
            frames = rec.cameras[aug.camera]
            window, labels = np.stack([frames[int(rec.frame_index[r])] for r in rows]), rec.steering[rows]
        window = aug.apply(window)
        if self.noise is not None:
            noise_rng = np.random.default_rng((self.seed, self.epoch, i, 1))
            if noise_rng.random() < NOISE_P:
                window = np.stack([self.noise.apply(f, noise_rng) for f in window])
        x = np.stack([preprocess(f, rec.spec, np.uint8) for f in window])
        y = np.clip(aug.steering(labels), -1.0, 1.0).astype(np.float32)
        if self.time_unit == "frame":
            dt = np.ones(self.seq_len, np.float32)
        else:
            dt = elapsed_dt(rec.t[rows], self.nominal_dt)
        return torch.from_numpy(x), torch.from_numpy(y), torch.from_numpy(dt)

    def recovery_sample(self, rec: Recording, row: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(1, H, W, 3) view of row `row` from a random deviation, and its (1,) return-to-path label."""
        if id(rec) not in self._paths:
            self._paths[id(rec)] = path_of(rec.t, rec.speed_mph, rec.steering)
        offset, heading = recovery.draw_deviation(rng, self.heading_deg)
        camera, at = recovery.nearest_camera(rec.cameras, offset)
        frames = rec.cameras[camera]
        band = (frames.lo, frames.lo + frames.band.shape[1]) if isinstance(frames, BandFrames) else None
        view = recovery.synthesised_view(frames[int(rec.frame_index[row])], offset - at, heading, band,
                                         sky=rec.spec["rows"][0] < recovery.UDACITY_CAMERA.horizon_row)
        label = recovery.return_steering(self._paths[id(rec)], float(rec.steering[row]), row, offset, heading,
                                         return_mph=self.return_mph)
        return view[None], np.array([label], np.float32)


class Joined(torch.utils.data.ConcatDataset):
    """Several WindowDatasets as one (e.g. the recordings and the on-policy drives of DAgger
    rounds), each told the epoch."""

    def set_epoch(self, epoch: int) -> None:
        for ds in self.datasets:
            ds.set_epoch(epoch)

    def labels(self) -> np.ndarray:
        return np.concatenate([ds.labels() for ds in self.datasets])

    def weights(self) -> np.ndarray:
        return np.concatenate([ds.weights() for ds in self.datasets])


BALANCE_BIN = 0.1  # normalised steering: the width of the |label| bins that balance_weights counts


def balance_weights(labels: np.ndarray, power: float, weights: np.ndarray | None = None) -> np.ndarray:
    """Sampling probabilities that lift the rare large steering: each item weighted by the
    count of items in its |label| bin (BALANCE_BIN wide) to the power -`power` (0: uniform;
    1: every bin drawn equally often), times its own weight (`weights`, e.g. its recording's),
    normalised to sum to 1. The bins count weighted items."""
    weights = np.ones(len(labels)) if weights is None else np.asarray(weights, np.float64)
    bins = np.minimum((np.abs(labels) / BALANCE_BIN).astype(int), int(round(1 / BALANCE_BIN)))
    counts = np.bincount(bins, weights=weights)
    w = weights * counts[bins] ** -power
    return w / w.sum()
