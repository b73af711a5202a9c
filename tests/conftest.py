"""Shared fixtures: paths into ../shared (skipped cleanly when absent) and small model files."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("BIDIL_SHARED", ROOT.parent / "shared"))
UDACITY = SHARED / "data" / "udacity"
CHECKPOINTS = SHARED / "paper" / "checkpoints" / "udacity"
KERAS_REFERENCE = SHARED / "paper" / "keras_reference.npz"


def need(path: Path) -> Path:
    """Skip the calling test when a file from ../shared is not there."""
    if not path.exists():
        pytest.skip(f"{path} not present (../shared is optional)")
    return path


def checkpoint_file(name: str) -> Path:
    """The authors' checkpoint for architecture `name`, e.g. cnn_dncp_v2."""
    need(CHECKPOINTS)
    found = sorted(CHECKPOINTS.glob(f"{name}_model-*.h5"))
    if not found:
        pytest.skip(f"no checkpoint for {name} in {CHECKPOINTS}")
    return found[0]


@pytest.fixture
def tiny_model(tmp_path):
    """A freshly initialised cnn_dncp_v2 model file (seeded)."""
    import torch

    from models.checkpoint import save_model
    from models.nets import DriveNet

    torch.manual_seed(0)
    return save_model(tmp_path / "v2.pt", DriveNet("cnn_dncp_v2").eval(), provenance={"source": "test"})


def run_cli(*args: str, timeout: float = 120):
    """Run an installed console script (bidil-*) as a user would: returns CompletedProcess."""
    import subprocess

    exe = Path(sys.executable).parent / args[0]
    assert exe.exists(), f"{exe} is not installed; pip install -e '.[test]' first"
    return subprocess.run([str(exe), *args[1:]], capture_output=True, text=True, timeout=timeout, cwd=ROOT)
