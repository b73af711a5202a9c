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


class RunningServer:
    """A `bidil-drive` subprocess on a free loopback port; its log lines collect in `lines`."""

    def __init__(self, server) -> None:
        self.proc, self.port, self.lines = server.proc, server.port, server.lines
        self.url = server.url
        self.http = f"http://127.0.0.1:{self.port}"

    def log_since(self, mark: int) -> list[str]:
        return self.lines[mark:]

    def wait_for_line(self, text: str, timeout: float = 10.0) -> str:
        import time

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if text in line:
                    return line
            time.sleep(0.05)
        raise AssertionError(f"no log line with {text!r}; got:\n" + "\n".join(self.lines[-20:]))


def start_server(*args: str):
    """Start `bidil-drive ARGS` on a free port and wait for its start line. Use as a context."""
    import contextlib

    from recordings.replay import drive_server

    @contextlib.contextmanager
    def run():
        with drive_server(list(args)) as server:
            yield RunningServer(server)

    return run()


@pytest.fixture(scope="session")
def model_file(tmp_path_factory):
    """A seeded, untrained cnn_dncp_v2 model file (time unit "frame"), shared by a session."""
    import torch

    from models.checkpoint import save_model
    from models.nets import DriveNet

    torch.manual_seed(0)
    return save_model(tmp_path_factory.mktemp("model") / "v2.pt", DriveNet("cnn_dncp_v2").eval())


def synthetic_jpeg(seed: int, size=(320, 160), quality: int = 90) -> bytes:
    """A road-like 320x160 JPEG (sky, grass, a grey road bending with `seed`)."""
    import cv2
    import numpy as np

    w, h = size
    img = np.zeros((h, w, 3), dtype=np.uint8)
    img[: h // 3] = (235, 206, 135)  # BGR sky
    img[h // 3:] = (60, 140, 60)     # grass
    rng = np.random.default_rng(seed)
    bend = rng.uniform(-60, 60)
    pts = np.array([[w // 2 - 20 + bend, h // 3], [w // 2 + 20 + bend, h // 3], [w - 10, h - 1], [10, h - 1]], np.int32)
    cv2.fillPoly(img, [pts], (110, 110, 110))
    img = cv2.add(img, rng.integers(0, 20, img.shape, dtype=np.uint8))
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()
