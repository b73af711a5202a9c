"""The NCP stage's options (models/train_ncps.py), declared and checked in one place for the
scripts that train a stage: bidil-train --freeze-trunk and closed_loop_lodo's stateful recipes.
No torch here: the experiment scripts parse their arguments before they import it."""

from __future__ import annotations

import argparse


def add_stage_options(p: argparse.ArgumentParser, scope: str) -> None:
    """Declare --min-tau, --max-frame-step and --ncp-scale on `p`, each help opened by `scope`
    (which runs they change)."""
    p.add_argument("--min-tau", type=float, default=0.0, metavar="S",
                   help=f"{scope}: keep every LTC neuron's leak time constant (cm / gleak, how long it holds "
                        f"its potential while its synapses are quiet) at least S seconds (default 0: no floor)")
    p.add_argument("--max-frame-step", type=int, default=2, metavar="K",
                   help=f"{scope}: the quarter of the runs at a lower frame rate take every k-th frame, k drawn "
                        f"from 2 to K (default 2: every 2nd), so the LTCs learn at down to 1/K of the rate")
    p.add_argument("--ncp-scale", type=float, default=1.0, metavar="F",
                   help=f"{scope}: train fresh NCPs with F times the architecture's inter and command neurons "
                        f"in place of the frame model's own (default 1: its own NCPs)")


def check_stage_options(min_tau: float, max_frame_step: int, ncp_scale: float) -> None:
    """Raise ValueError, naming the option, for a stage option out of its range."""
    if not min_tau >= 0:
        raise ValueError("--min-tau must be >= 0 (seconds)")
    if max_frame_step < 2:
        raise ValueError("--max-frame-step must be at least 2")
    if not ncp_scale > 0:
        raise ValueError("--ncp-scale must be > 0")
