"""bidil-import and bidil-predict: thin layers over models.keras_import and models.policy."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from models.checkpoint import ModelFileError, load_model, save_model
from models.keras_import import KerasImportError, import_keras
from models.policy import STATE_MODES, DrivePolicy
from models.preprocess import read_image


def fail(message: str, code: int = 2) -> "NoReturn":  # noqa: F821
    """Print one error line and exit (2: unusable input)."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(code)


def import_main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="bidil-import", description="Convert an authors' Keras .h5 checkpoint to a model file.")
    p.add_argument("checkpoint", type=Path, help="the .h5 file")
    p.add_argument("-o", "--out", type=Path, required=True, help="the model file to write (.pt)")
    p.add_argument("--force", action="store_true", help="replace OUT if it exists")
    a = p.parse_args(argv)
    try:
        net, provenance = import_keras(a.checkpoint)
        save_model(a.out, net, time_unit="frame", provenance=provenance, overwrite=a.force)
    except (KerasImportError, FileExistsError) as e:
        fail(str(e))
    print(f"{a.out}: {net.arch} from {a.checkpoint.name}")


def predict_main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="bidil-predict", description="Print '<file>,<steering>' per image, in order.")
    p.add_argument("model", type=Path)
    p.add_argument("images", type=Path, nargs="+")
    p.add_argument("--state", choices=STATE_MODES, default="auto",
                   help="keep: carry the hidden state through the images as a drive does; reset: every image "
                        "from a zero state; auto (default): keep for models trained with state, else reset")
    p.add_argument("--dt", type=float, default=None,
                   help="seconds between consecutive images (models trained in seconds; default: their nominal)")
    a = p.parse_args(argv)
    try:
        net, record = load_model(a.model)
    except ModelFileError as e:
        fail(str(e))
    policy = DrivePolicy(net, record, state_mode=a.state)
    for i, image in enumerate(a.images):
        try:
            frame = read_image(image)
            steering = policy.step(frame, None if i == 0 else a.dt)
        except (OSError, ValueError) as e:
            fail(f"{image}: {e}")
        print(f"{image},{steering:.6f}", flush=True)
