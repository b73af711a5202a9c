"""Training-only augmentation of raw RGB camera frames, the classic behavioural-cloning recipe.

With probability p (default 0.6) a sample is augmented by all of:
- camera choice: centre, left (steering +0.2) or right (steering -0.2), where the log has them;
- horizontal flip with probability 1/2 (steering negated);
- shift by up to +-50 px in x and +-5 px in y (steering +0.002 per px of x);
- a random shadow: one side of a random line through the image darkened;
- brightness scaled by U(0.5, 1.5), clipped to 0..255;
- with ``brightness_shift`` > 0 (``bidil-train --brightness-shift``, default 0), brightness also
  shifted by U(-brightness_shift, brightness_shift) of the full scale, as models/perturb.py's
  ``brightness:DELTA`` shifts it;
- with ``colour_gain`` > 0 (``bidil-train --colour-gain``, default 0), each of the R, G and B
  channels also scaled by its own U(1 - colour_gain, 1 + colour_gain): the road's and the
  verge's colours move, so that a model learns the road from more than its colour;
- with ``cast_shadow`` > 0 (``bidil-train --cast-shadow``, default 0), that share of the shadows
  is cast instead of a half plane: blobs of two scales of smooth noise over 10 to 80% of the
  frame, each channel darkened to 0.25 to 0.6 and blue kept more than red (ambient sky light),
  as the simulator draws terrain and trees at its higher graphics qualities.
One draw (``Augmentation``) applies to a whole sequence window, so the window stays coherent.
Steering is normalised [-1, 1].
"""

from __future__ import annotations

import functools

from dataclasses import dataclass, replace

import cv2
import numpy as np

CAMERA_OFFSET = {"center": 0.0, "left": 0.2, "right": -0.2}
SHIFT_X, SHIFT_Y, STEER_PER_PX = 50.0, 5.0, 0.002


@dataclass(frozen=True)
class Augmentation:
    """One draw of the random transforms; ``apply`` uses it on every frame of a window."""

    camera: str = "center"
    flip: bool = False
    shift_x: float = 0.0
    shift_y: float = 0.0
    shadow: tuple[float, float, float, float] | None = None  # x1, x2 (top, bottom) as fractions, side, darkness
    brightness: float = 1.0
    brightness_shift: float = 0.0  # added to every channel after the gain, a fraction of full scale (255)
    channel_gains: tuple[float, float, float] | None = None  # R, G, B gains after the brightness (colour_gain)
    cast_shadow: tuple[int, float, float, float, float] | None = None  # mask seed, coverage, R, G, B gains in it

    def steering(self, steering: float | np.ndarray):
        s = steering + CAMERA_OFFSET[self.camera]
        s = -s if self.flip else s
        return s + STEER_PER_PX * self.shift_x

    def apply(self, frames: np.ndarray) -> np.ndarray:
        """RGB uint8 frames (H, W, 3) or a window (T, H, W, 3) -> augmented, same shape, uint8.

        The camera is chosen by the caller. Shadow and brightness are two gains per pixel
        (shadowed or not), applied through 256-entry tables computed once per call, so a window
        of T frames costs T table look-ups instead of T float passes over every pixel.
        """
        if not (self.flip or self.shift_x or self.shift_y or self.shadow or self.brightness != 1.0
                or self.brightness_shift or self.channel_gains or self.cast_shadow):
            return frames  # nothing to draw (the camera itself is chosen by the caller)
        window = frames if frames.ndim == 4 else frames[None]
        h, w = window.shape[1:3]
        lit, shadowed, mask = self._tables(h, w)
        out = np.empty(window.shape, np.uint8)
        m = np.float32([[1, 0, self.shift_x], [0, 1, self.shift_y]])
        for img, dst in zip(window, out):
            img = cv2.flip(img, 1) if self.flip else img
            if self.shift_x or self.shift_y:
                img = cv2.warpAffine(np.ascontiguousarray(img), m, (w, h), borderMode=cv2.BORDER_REPLICATE)
            img = np.ascontiguousarray(img)
            cv2.LUT(img, lit, dst=dst)
            if mask is not None:
                cv2.copyTo(cv2.LUT(img, shadowed), mask, dst)
        return out if frames.ndim == 4 else out[0]

    def _tables(self, h: int, w: int):
        """(lit, shadowed) uint8 look-up tables (one per channel, (1, 256, 3), with channel_gains)
        and the (h, w) uint8 shadow mask, or None."""
        v = np.arange(256, dtype=np.float32)
        if self.channel_gains is not None:
            v = v[None, :, None] * np.float32(self.channel_gains)[None, None, :]
        offset = np.float32(255 * self.brightness_shift)
        lit = np.clip(v * np.float32(self.brightness) + offset, 0, 255).astype(np.uint8)
        if self.cast_shadow is not None:
            seed, coverage, *gains = self.cast_shadow
            v = (v if v.ndim == 3 else v[None, :, None]) * np.float32(gains)[None, None, :]
            shadowed = np.clip(v * np.float32(self.brightness) + offset, 0, 255).astype(np.uint8)
            return lit, shadowed, cast_mask(h, w, seed, coverage)
        if self.shadow is None:
            return lit, None, None
        x1, x2, side, dark = self.shadow
        shadowed = np.clip(v * np.float32(dark) * np.float32(self.brightness) + offset, 0, 255).astype(np.uint8)
        ys, xs = _grid(h, w)
        left_of_line = (xs - x1 * w) * h - (x2 * w - x1 * w) * ys < 0
        mask = left_of_line if side < 0.5 else ~left_of_line
        return lit, shadowed, mask.astype(np.uint8)


def cast_mask(h: int, w: int, seed: int, coverage: float) -> np.ndarray:
    """An (h, w) uint8 mask, 1 in the shadow: the share `coverage` of the pixels where a smooth
    random field (n x 2n cells, n from 2 to 4, cubic, plus 16 x 32 cells at a third of the weight,
    for ragged edges) is highest. Deterministic in `seed`."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 5))
    field = (cv2.resize(rng.random((n, 2 * n), np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
             + cv2.resize(rng.random((16, 32), np.float32), (w, h), interpolation=cv2.INTER_LINEAR) / 3)
    k = min(h * w - 1, int(round((1 - coverage) * h * w)))
    return (field > np.partition(field.ravel(), k)[k]).astype(np.uint8)


@functools.lru_cache(maxsize=4)
def _grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """np.mgrid[0:h, 0:w], made once per frame size (it cost more than the rest of a shadow)."""
    ys, xs = np.mgrid[0:h, 0:w]
    ys.flags.writeable = xs.flags.writeable = False
    return ys, xs


def check_light(brightness_shift: float, colour_gain: float, augment_p: float, cast_shadow: float = 0.0) -> None:
    """Raise ValueError, naming the option, for a light setting out of its range, or one set where
    no frame is augmented (`augment_p` 0)."""
    if not 0 <= cast_shadow <= 1 or (cast_shadow and not augment_p):
        raise ValueError("--cast-shadow is a share of the shadows, 0 to 1, for augmented frames (--augment-p > 0)")
    if not 0 <= brightness_shift <= 1 or (brightness_shift and not augment_p):
        raise ValueError("--brightness-shift is a fraction of full scale, 0 to 1, for augmented frames (--augment-p > 0)")
    if not 0 <= colour_gain < 1 or (colour_gain and not augment_p):
        raise ValueError("--colour-gain is a gain's range around 1, from 0 to below 1, for augmented frames "
                         "(--augment-p > 0)")


def draw(rng: np.random.Generator, p: float = 0.6, cameras: tuple[str, ...] = ("center",),
         brightness_shift: float = 0.0, colour_gain: float = 0.0, cast_shadow: float = 0.0) -> Augmentation:
    """A random Augmentation: identity with probability 1 - p. `brightness_shift` (a fraction of
    full scale, 0 to 1): the shift's range; `colour_gain` (0 to 1): each channel's gain's range
    around 1; `cast_shadow` (0 to 1): the share of cast shadows. They are drawn last, so that 0
    leaves every other draw as it was."""
    if rng.random() >= p:
        return Augmentation()
    camera = str(rng.choice(cameras))
    flip = bool(rng.random() < 0.5)
    shift_x, shift_y = float(rng.uniform(-SHIFT_X, SHIFT_X)), float(rng.uniform(-SHIFT_Y, SHIFT_Y))
    light = draw_light(rng, brightness_shift, colour_gain, cast_shadow)
    return replace(light, camera=camera, flip=flip, shift_x=shift_x, shift_y=shift_y)


def draw_light(rng: np.random.Generator, brightness_shift: float = 0.0, colour_gain: float = 0.0,
               cast_shadow: float = 0.0) -> Augmentation:
    """The light of a random Augmentation only, drawn as `draw` draws it: a shadow, the brightness
    scaled by U(0.5, 1.5), then shifted and each channel's gain drawn as `draw`'s arguments say.
    The NCP stage reads features of frames lit so (models/train_ncps.py, --colour-gain)."""
    aug = Augmentation(
        shadow=(float(rng.random()), float(rng.random()), float(rng.random()), float(rng.uniform(0.4, 0.8))),
        brightness=float(rng.uniform(0.5, 1.5)),
    )
    if brightness_shift > 0:
        aug = replace(aug, brightness_shift=float(rng.uniform(-brightness_shift, brightness_shift)))
    if colour_gain > 0:
        gains = rng.uniform(1 - colour_gain, 1 + colour_gain, 3)
        aug = replace(aug, channel_gains=(float(gains[0]), float(gains[1]), float(gains[2])))
    if cast_shadow > 0 and rng.random() < cast_shadow:
        dark, blue = float(rng.uniform(0.25, 0.6)), float(rng.uniform(0.0, 0.5))
        aug = replace(aug, shadow=None, cast_shadow=(int(rng.integers(2**31)), float(rng.uniform(0.1, 0.8)),
                                                     dark, dark * (1 + blue / 2), dark * (1 + blue)))
    return aug
