"""How many CPU threads a command gives torch (and OpenCV and onnxruntime).

A drive steps the model one frame at a time (batch 1). Torch's intra-op pool spins its threads
against whatever else the machine runs, and the Udacity simulator runs on the same machine: with
one of 2 cores busy, 2 threads gave bidil-drive a p99 of 153 ms against 11 ms with 1 thread
(the README's server benchmark). So every command that steps a model frame by frame (bidil-drive,
bidil-eval, and the servers that bidil-replay --model and bidil-sim --model start) uses 1 thread
unless told otherwise with --threads. Training works on batches and keeps torch's default (one
thread per core); it prints how many it uses.
"""

from __future__ import annotations

import argparse
import os

STEP_THREADS = 1  # the measured default for batch-1 stepping


def add_threads_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threads", type=int, metavar="N",
                   help=f"CPU threads for the model (default {STEP_THREADS}: a frame-at-a-time step gains nothing "
                        "from more, and more threads stall when the simulator shares the CPU)")


def use_step_threads(threads: int | None) -> int:
    """Set torch's and OpenCV's thread counts for frame-by-frame stepping; returns the count.
    Call it before the first model runs."""
    import cv2
    import torch

    n = STEP_THREADS if threads is None else threads
    if not 1 <= n <= (os.cpu_count() or 1) * 4:
        raise ValueError(f"--threads must be 1..{(os.cpu_count() or 1) * 4}, got {n}")
    torch.set_num_threads(n)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:
        pass  # already set, or a parallel region already ran: the intra-op count above is what matters
    cv2.setNumThreads(n)
    return n
