"""DrivePolicy: a model file's network plus its hidden state, one RGB frame in, steering out."""

from __future__ import annotations

import math

import numpy as np
import torch

from models.nets import DriveNet, State
from models.preprocess import preprocess

STATE_MODES = ("auto", "keep", "reset")
# Real elapsed time fed to a model trained in seconds is clamped to this range (seconds):
# a stall of the simulator must not throw the LTC's state far ahead in time.
DT_RANGE_S = (0.01, 0.5)


def resolve_device(name: str) -> str:
    """auto -> cuda when available, else cpu; cuda without a GPU is an error."""
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda, but no CUDA device is available")
    return name


def default_state_mode(record: dict) -> str:
    """keep for models trained with a carried state (time unit "second"), reset otherwise."""
    return "keep" if record["time_unit"] == "second" else "reset"


class DrivePolicy:
    """Stateful steering for one drive.

    ``state_mode="keep"`` carries the LTC state from frame to frame (reset only by ``reset()``);
    ``"reset"`` starts every frame from the zero state, as the paper's code did; ``"auto"``
    (the default) keeps the state for models trained with it (sequence mode, time unit
    "second") and resets it for models trained one frame at a time from a zero state (the
    authors' and frame-mode models), whose LTCs never saw a carried state.

    `net` is a DriveNet, or an exported step in onnxruntime (models.onnx_step.OnnxNet), which
    has the same initial_state / step interface.
    """

    def __init__(self, net: DriveNet, record: dict, state_mode: str = "auto",
                 device: str | torch.device = "cpu") -> None:
        if state_mode not in STATE_MODES:
            raise ValueError(f"state mode must be one of {STATE_MODES}, got {state_mode!r}")
        self.net = net.to(device).eval()
        self.record = record
        self.spec = record["preprocess"]
        self.time_unit = record["time_unit"]
        self.nominal_dt_s = float(record["nominal_dt_s"])
        self.state_mode = default_state_mode(record) if state_mode == "auto" else state_mode
        self.device = torch.device(device)
        self.state: State = ()
        self.reset()

    def reset(self) -> None:
        """Back to the zero state (a new drive)."""
        self.state = tuple(h.to(self.device) for h in self.net.initial_state(1))

    def model_dt(self, elapsed_s: float | None) -> float:
        """Elapsed seconds since the previous frame -> dt in the model's time unit.

        "frame" models (the authors') were trained with 1.0 per frame, whatever the clock said.
        "second" models get the real time, clamped to DT_RANGE_S; the first frame of a drive
        (elapsed None) gets the nominal frame period the model was trained on.
        """
        if self.time_unit == "frame":
            return 1.0
        if elapsed_s is None or not math.isfinite(elapsed_s):
            return self.nominal_dt_s
        lo, hi = DT_RANGE_S
        return min(max(float(elapsed_s), lo), hi)

    @torch.no_grad()
    def step(self, frame_rgb: np.ndarray, elapsed_s: float | None = None) -> float:
        """One RGB uint8 frame (as the camera gives it) -> normalised steering (may be NaN)."""
        # uint8: the network converts to float32 once (a float32 input would be copied again)
        x = torch.from_numpy(preprocess(frame_rgb, self.spec, np.uint8)).to(self.device).unsqueeze(0)
        if self.state_mode == "reset":
            self.reset()
        y, state = self.net.step(x, self.state, self.model_dt(elapsed_s))
        steering = float(y[0])
        if math.isfinite(steering):
            self.state = state
        else:
            self.reset()  # a NaN state would poison every later frame
        return steering
