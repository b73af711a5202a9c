"""Where a recording pauses and which part of it is held out: properties of the recordings that
training (models.dataset), bidil-eval and the recorded world (recordings.worlds.recorded) share.
Times in seconds."""

from __future__ import annotations

from typing import Sized

import numpy as np


def gap_threshold_s(t: np.ndarray) -> float:
    """The shortest pause between two rows that cuts a recording: 5 median frame periods, at
    least 0.5 s (t: the rows' times, seconds)."""
    d = np.diff(t)
    return max(0.5, 5.0 * float(np.median(d))) if len(d) else 0.5


def val_start(rows: Sized, val_frac: float) -> int:
    """The first row of the held-out part of a recording (or of any sequence of its rows): its
    last `val_frac` (training, bidil-eval --part val and bidil-replay --closed-loop --part val)."""
    return int(round(len(rows) * (1.0 - val_frac)))
