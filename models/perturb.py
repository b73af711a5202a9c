"""Seeded camera perturbations for robustness tests (bidil-eval --perturb).

Lechner et al. (Nature Machine Intelligence 2020, "Neural circuit policies enabling auditable
autonomy") perturbed camera images scaled to [0, 1] with Gaussian noise of variance 0.1, 0.2 and
0.3. The same, plus brightness and blur, applied to the RGB uint8 camera frame before the
model's own preprocessing:

- ``gaussian:VAR``: x + N(0, VAR) on [0, 1], clipped to [0, 1];
- ``brightness:DELTA``: x + DELTA on [0, 1] (negative darkens), clipped;
- ``blur:SIGMA``: Gaussian blur, SIGMA in pixels of the 320x160 camera frame;
- ``gamma:G``: x ** G on [0, 1] (G > 1 darkens the mid-tones, G < 1 lightens them);
- ``jpeg:Q``: the frame encoded as a JPEG of quality Q (1 to 100) and decoded, its blocks and
  ringing (the simulator's own frames are JPEGs of about quality 75).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

KINDS = ("gaussian", "brightness", "blur", "gamma", "jpeg")
NOISE_P = 0.3  # bidil-train --camera-noise: the share of training runs read perturbed


@dataclass(frozen=True)
class Perturbation:
    kind: str
    amount: float

    @property
    def name(self) -> str:
        return f"{self.kind}:{self.amount:g}"

    def apply(self, frame_rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """A perturbed copy of an RGB uint8 frame."""
        if self.kind == "blur":
            return cv2.GaussianBlur(frame_rgb, (0, 0), self.amount) if self.amount > 0 else frame_rgb.copy()
        if self.kind == "jpeg":
            ok, buf = cv2.imencode(".jpg", frame_rgb, [cv2.IMWRITE_JPEG_QUALITY, int(round(self.amount))])
            return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if ok else frame_rgb.copy()
        x = frame_rgb.astype(np.float32) / 255.0
        if self.kind == "gaussian":
            x += rng.normal(0.0, np.sqrt(self.amount), x.shape).astype(np.float32)
        elif self.kind == "gamma":
            x = np.power(x, self.amount)
        else:
            x += self.amount
        return (np.clip(x, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def parse_perturbation(text: str) -> Perturbation:
    """``gaussian:0.1`` -> Perturbation("gaussian", 0.1); ValueError with the accepted forms."""
    kind, _, amount = text.partition(":")
    try:
        value = float(amount)
    except ValueError:
        value = float("nan")
    if kind not in KINDS or not np.isfinite(value):
        raise ValueError(f"--perturb takes {', '.join(k + ':X' for k in KINDS)} (for example gaussian:0.1), got {text!r}")
    if kind in ("gaussian", "blur") and value < 0:
        raise ValueError(f"{kind} takes a non-negative amount, got {value:g}")
    if kind == "gamma" and value <= 0:
        raise ValueError(f"gamma takes a positive exponent, got {value:g}")
    if kind == "jpeg" and not 1 <= value <= 100:
        raise ValueError(f"jpeg takes a quality from 1 to 100, got {value:g}")
    return Perturbation(kind, value)
