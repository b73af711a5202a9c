"""Model files (``model.pt``): architecture, hyper-parameters, weights, preprocessing, provenance.

A model file is a ``torch.save`` of a dict of plain data and tensors. It is read with
``torch.load(weights_only=True)`` only, so loading never unpickles code; the network is rebuilt
from the stored config (nanoGPT style) and the stored wiring adjacency.

Keys: format, format_version, arch, input_hw, wirings, ode_unfolds, epsilon, preprocess,
time_unit ("frame": every step is dt 1.0, as the authors trained; "second": real elapsed
seconds), nominal_dt_s (the training frame period, fed on a drive's first frame), steering (how labels were normalised), provenance, metrics, state_dict;
bins and readout only for a network whose head predicts steering bins (models.nets).
"""

from __future__ import annotations

import os
import pickle
import re
import warnings
import zipfile
from pathlib import Path

import torch

from models.nets import ARCHITECTURES, DriveNet
from models.preprocess import UDACITY_YUV
from models.wiring import Wiring

FORMAT = "bidil-drive/model"
FORMAT_VERSION = 1
TIME_UNITS = ("frame", "second")
# Udacity labels are normalised steering in [-1, 1]; the simulator multiplies by 25 degrees.
UDACITY_STEERING = {"unit": "normalized", "degrees_at_1": 25.0}


REQUIRED = ("arch", "input_hw", "wirings", "ode_unfolds", "epsilon", "preprocess", "time_unit", "nominal_dt_s",
            "steering", "provenance", "state_dict")


class ModelFileError(Exception):
    """A model file that cannot be used; the message is one line that says why."""


def model_record(net: DriveNet, *, preprocess: dict = UDACITY_YUV, time_unit: str = "frame",
                 steering: dict = UDACITY_STEERING, provenance: dict | None = None,
                 metrics: dict | None = None, nominal_dt_s: float = 0.1) -> dict:
    """The dict that a model file holds for `net`."""
    if time_unit not in TIME_UNITS:
        raise ValueError(f"time_unit must be one of {TIME_UNITS}, got {time_unit!r}")
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "arch": net.arch,
        "input_hw": list(net.input_hw),
        "wirings": [w.to_dict() for w in net.wirings],
        "ode_unfolds": net.ncps[0].ode_unfolds if len(net.ncps) else 6,
        "epsilon": net.ncps[0].epsilon if len(net.ncps) else 1e-8,
        "preprocess": dict(preprocess),
        "time_unit": time_unit,
        "nominal_dt_s": float(nominal_dt_s),
        "steering": dict(steering),
        "provenance": dict(provenance or {}),
        "metrics": dict(metrics or {}),
        "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
        **({"bins": net.bins, "readout": net.readout} if net.bins else {}),
    }


def save_model(path: str | os.PathLike, net: DriveNet, *, overwrite: bool = False, **meta) -> Path:
    """Write a model file atomically (temp file + rename). Refuses to overwrite unless asked."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (or --force) to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(model_record(net, **meta), tmp)
    os.replace(tmp, path)
    return path


def read_record(path: str | os.PathLike) -> dict:
    """Read and validate a model file's dict without building the network."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: no such model file")
    if not zipfile.is_zipfile(path):
        raise ModelFileError(f"{path}: not a readable model file (truncated or foreign: not a torch archive)")
    try:
        with warnings.catch_warnings():  # torch warns about foreign pickles; the error says it once
            warnings.simplefilter("ignore")
            rec = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(e))
        what = f" ({found.group(1)})" if found else ""
        raise ModelFileError(f"{path}: refused, it holds Python objects, not only weights and data{what}") from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError) as e:
        raise ModelFileError(f"{path}: not a readable model file (truncated or foreign: {type(e).__name__})") from None
    if not isinstance(rec, dict) or rec.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not a bidil-drive model file")
    version = rec.get("format_version")
    if version != FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: model file format version {version!r}, this bidil-drive reads version {FORMAT_VERSION}"
        )
    missing = [k for k in REQUIRED if k not in rec]
    if missing:
        raise ModelFileError(f"{path}: model file lacks {', '.join(missing)}")
    if rec.get("arch") not in ARCHITECTURES:
        raise ModelFileError(f"{path}: unknown architecture {rec.get('arch')!r}")
    if rec.get("time_unit") not in TIME_UNITS:
        raise ModelFileError(f"{path}: unknown time unit {rec.get('time_unit')!r}")
    return rec


def load_model(path: str | os.PathLike, device: str | torch.device = "cpu") -> tuple[DriveNet, dict]:
    """Rebuild the network of a model file; returns (net in eval mode, the file's dict)."""
    rec = read_record(path)
    try:
        net = DriveNet(rec["arch"], rec["input_hw"], [Wiring.from_dict(w) for w in rec["wirings"]],
                       rec["ode_unfolds"], rec["epsilon"], rec.get("bins", 0), rec.get("readout", "mean"))
        net.load_state_dict(rec["state_dict"])
    except (KeyError, ValueError, TypeError, RuntimeError) as e:
        line = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ModelFileError(f"{path}: weights do not fit architecture {rec['arch']!r} ({line[:160]})") from None
    return net.to(device).eval(), rec
