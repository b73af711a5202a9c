"""bidil-video: a video of a recorded drive (a `bidil-drive --record` folder), like the classic video.py."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2

from recordings.logs.driving_log import DrivingLogError, read_driving_log


def write_video(folder: Path, out: Path, fps: float = 60.0) -> int:
    """Write the centre frames of a recording, in log order, as an MP4; returns the frame count."""
    log = read_driving_log(folder)
    if not log.frames:
        raise DrivingLogError(f"{folder}: no frames to put in a video")
    first = cv2.imread(str(log.frames[0].center))
    if first is None:
        raise DrivingLogError(f"{log.frames[0].center}: not a readable image")
    h, w = first.shape[:2]
    tmp = out.with_name(out.stem + ".part" + out.suffix)
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise OSError(f"OpenCV cannot write {out}")
    from tqdm import tqdm

    n = 0
    for f in tqdm(log.frames, desc="video", unit="frame", file=sys.stderr):
        img = cv2.imread(str(f.center))
        if img is None or img.shape[:2] != (h, w):
            continue
        writer.write(img)
        n += 1
    writer.release()
    tmp.replace(out)
    return n


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="bidil-video", description=__doc__.splitlines()[0])
    p.add_argument("folder", type=Path, help="a recording (driving_log.csv + IMG/)")
    p.add_argument("--fps", type=float, default=60.0)
    p.add_argument("-o", "--out", type=Path, help="the video (default FOLDER.mp4)")
    p.add_argument("--force", action="store_true", help="replace OUT if it exists")
    a = p.parse_args(argv)
    out = a.out or a.folder.with_suffix(".mp4")
    try:
        if out.exists() and not a.force:
            raise DrivingLogError(f"{out} exists; pass --force to replace it")
        if a.fps <= 0:
            raise DrivingLogError("--fps must be > 0")
        n = write_video(a.folder, out, a.fps)
    except (DrivingLogError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2)
    print(f"{out}: {n} frames at {a.fps:g} frames/s")


if __name__ == "__main__":
    main()
