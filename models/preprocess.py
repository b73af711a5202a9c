"""The ONE frame -> model-input function, shared by training, evaluation and the server.

A preprocessing spec is plain data stored in every model file, so a model is always fed the
way it was trained. Frames are RGB uint8 (H, W, 3); outputs are float32 (h, w, 3) in 0..255.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

# The paper's Udacity pipeline: rows 60:-25 of the 160x320 frame, 200x66 bilinear, RGB -> YUV.
UDACITY_YUV = {"name": "udacity_yuv", "frame_hw": [160, 320], "rows": [60, -25], "cols": [0, 0],
               "size_hw": [66, 200], "color": "yuv"}
# The paper's comma.ai pipeline: columns 40:-40 of the 160x320 frame, 120x80, RGB kept.
COMMA_RGB = {"name": "comma_rgb", "frame_hw": [160, 320], "rows": [0, 0], "cols": [40, -40],
             "size_hw": [80, 120], "color": "rgb"}
SPECS = {s["name"]: s for s in (UDACITY_YUV, COMMA_RGB)}
PAPER_TOP_ROW = UDACITY_YUV["rows"][0]  # the paper's crop starts at the horizon (row 59.5): the road up a hill is cut


CLAHE_CLIP, CLAHE_TILES = 3.0, (4, 2)  # cv2's contrast limit (the default), and the tiles across x down of the 200x66 input


def clahe_clip(clahe: bool | float) -> float:
    """The CLAHE contrast limit that `clahe` asks for: True is CLAHE_CLIP, False or 0 none (0.0),
    a number that limit (cv2's clipLimit: 1 leaves a tile's histogram nearly as it is)."""
    clip = CLAHE_CLIP if clahe is True else float(clahe or 0)
    if clip and not 1.0 <= clip <= 40.0:
        raise ValueError(f"--clahe: the contrast limit must be in [1, 40] (default {CLAHE_CLIP:g}), got {clip:g}")
    return clip


def spec_clahe_clip(spec: dict) -> float:
    """The CLAHE contrast limit a preprocessing spec equalises at (0.0: it does not)."""
    return spec.get("clahe_clip", CLAHE_CLIP) if spec.get("equalize") == "clahe" else 0.0


def udacity_yuv(top_row: int = PAPER_TOP_ROW, clahe: bool | float = False) -> dict:
    """The Udacity pipeline with its crop from row `top_row` (of 160) instead of the paper's 60: a
    crop from above the horizon keeps the road where it climbs a hill (bidil-train --crop-top).
    With `clahe`, the Y channel is also equalised tile by tile (contrast-limited adaptive histogram
    equalisation, CLAHE_TILES of the input, limit `clahe_clip(clahe)`), so that the road in a cast shadow
    keeps its edges (bidil-train --clahe). The same 200x66 input, so every architecture takes it;
    the paper's own spec at 60 without it."""
    if not 0 <= top_row <= PAPER_TOP_ROW:
        raise ValueError(f"--crop-top must be a row in [0, {PAPER_TOP_ROW}] (the paper's crop starts at {PAPER_TOP_ROW})")
    clip = clahe_clip(clahe)
    if top_row == PAPER_TOP_ROW and not clip:
        return UDACITY_YUV
    equalize = {} if not clip else {"equalize": "clahe"} if clip == CLAHE_CLIP else {"equalize": "clahe", "clahe_clip": clip}
    name = (UDACITY_YUV["name"] + (f"_top{top_row}" if top_row != PAPER_TOP_ROW else "")
            + (f"_clahe{'' if clip == CLAHE_CLIP else f'{clip:g}'}" if clip else ""))
    return {**UDACITY_YUV, "name": name, "rows": [top_row, UDACITY_YUV["rows"][1]], **equalize}


def is_udacity(spec: dict) -> bool:
    """Whether `spec` preprocesses the Udacity simulator's camera frames (their geometry is known)."""
    return spec["name"] == UDACITY_YUV["name"] or spec["name"].startswith(UDACITY_YUV["name"] + "_")


def _crop(a: np.ndarray, lo: int, hi: int, axis: int) -> np.ndarray:
    stop = a.shape[axis] + hi if hi <= 0 else hi
    return a[lo:stop] if axis == 0 else a[:, lo:stop]


def preprocess(frame_rgb: np.ndarray, spec: dict = UDACITY_YUV, dtype=np.float32) -> np.ndarray:
    """Crop, resize (bilinear) and convert one RGB uint8 frame; returns (h, w, 3), 0..255.

    float32 by default; ``dtype=np.uint8`` holds the very same integer values in a quarter of the
    memory (the training data loader uses it; the networks take either).
    """
    expected = tuple(spec["frame_hw"])
    if frame_rgb.ndim != 3 or frame_rgb.shape[2] != 3 or frame_rgb.shape[:2] != expected:
        raise ValueError(f"expected an RGB frame of {expected[0]}x{expected[1]}, got shape {frame_rgb.shape}")
    a = _crop(_crop(frame_rgb, *spec["rows"], axis=0), *spec["cols"], axis=1)
    h, w = spec["size_hw"]
    a = cv2.resize(np.ascontiguousarray(a), (w, h), interpolation=cv2.INTER_LINEAR)
    if spec["color"] == "yuv":
        a = cv2.cvtColor(a, cv2.COLOR_RGB2YUV)
    if clip := spec_clahe_clip(spec):
        a[..., 0] = _clahe(clip).apply(np.ascontiguousarray(a[..., 0]))
    return a.astype(dtype, copy=False)


@functools.lru_cache(maxsize=4)
def _clahe(clip: float):
    """One cv2 CLAHE object per limit (it is stateless between calls; making one costs more than using it)."""
    return cv2.createCLAHE(clipLimit=clip, tileGridSize=CLAHE_TILES)


def jpeg_size(data: bytes) -> tuple[int, int]:
    """(width, height) declared by a JPEG's frame header, read without decoding anything.

    Raises ValueError for data that is not a whole JPEG: no SOI marker, no frame header, or no
    EOI marker at the end (truncated). A tiny file may declare a huge size: check it first.
    """
    if data[:3] != b"\xff\xd8\xff":
        raise ValueError("not a JPEG (no start-of-image marker)")
    if not data.rstrip(b"\x00").endswith(b"\xff\xd9"):
        raise ValueError("truncated JPEG (no end-of-image marker)")
    i = 2
    while i + 9 < len(data):
        if data[i] != 0xFF:
            raise ValueError("corrupt JPEG (bad marker)")
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        length = int.from_bytes(data[i + 2:i + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):  # a start-of-frame
            return int.from_bytes(data[i + 7:i + 9], "big"), int.from_bytes(data[i + 5:i + 7], "big")
        i += 2 + length
    raise ValueError("corrupt JPEG (no frame header)")


def decode_jpeg(data: bytes) -> np.ndarray:
    """JPEG (or PNG) bytes -> RGB uint8 (H, W, 3). Raises ValueError on undecodable data."""
    buf = np.frombuffer(data, dtype=np.uint8)
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if bgr is None:
        raise ValueError("not a decodable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def read_image(path) -> np.ndarray:
    """An image file -> RGB uint8 (H, W, 3)."""
    with open(path, "rb") as f:
        return decode_jpeg(f.read())
