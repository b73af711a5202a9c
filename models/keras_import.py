"""Import the paper authors' Keras checkpoints (``.h5``) into bidil-drive model files.

Read with h5py only. The NCP wirings come from the adjacency matrices stored in each file's
``model_config``, not from re-running the wiring generator. Keras stores conv kernels as
(kh, kw, in, out), dense kernels as (in, out), and flattens NHWC feature maps in
(height, width, channel) order; PyTorch wants (out, in, kh, kw), (out, in) and (C, H, W).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py
import numpy as np
import torch

from models.nets import ARCHITECTURES, DriveNet
from models.wiring import Wiring


class KerasImportError(ValueError):
    """The .h5 file is not one of the authors' checkpoints."""


def _layer_weights(f: h5py.File, name: str) -> dict[str, np.ndarray]:
    g = f["model_weights"][name]
    out = {}
    for wname in g.attrs["weight_names"]:
        wname = wname.decode() if isinstance(wname, bytes) else wname
        out[wname.split("/")[-1].split(":")[0]] = np.asarray(g[wname])
    return out


def _infer_arch(layers: list[dict], cells: list[dict]) -> str:
    light = any(l["class_name"] == "MaxPooling2D" for l in layers)
    units = [c["units"] for c in cells]
    for arch, cfg in ARCHITECTURES.items():
        arch_units = [i + c + m for i, c, m, *_ in cfg["ncps"]]
        if (cfg["trunk"][1][0] == "pool") == light and arch_units == units:
            return arch
    raise KerasImportError(f"no architecture has a {'light' if light else 'PilotNet'} trunk and NCPs of {units} units")


def import_keras(path: str | Path) -> tuple[DriveNet, dict]:
    """Build a DriveNet holding the weights of an authors' ``.h5`` file; returns (net, provenance)."""
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise KerasImportError(f"{path}: not an HDF5 file ({e})") from None
    with f:
        if "model_config" not in f.attrs or "model_weights" not in f:
            raise KerasImportError(f"{path}: not a Keras model checkpoint (no model_config/model_weights)")
        cfg = json.loads(f.attrs["model_config"])
        layers = cfg["config"]["layers"]
        input_hw = layers[0]["config"]["batch_input_shape"][1:3]
        rnns = [l for l in layers if l["class_name"] == "RNN"]
        cells = [l["config"]["cell"]["config"] for l in rnns]
        arch = _infer_arch(layers, cells)
        wirings = [Wiring(np.asarray(c["adjacency_matrix"], dtype=np.int32),
                          np.asarray(c["sensory_adjacency_matrix"], dtype=np.int32), c["output_dim"])
                   for c in cells]
        unfolds = {c["ode_unfolds"] for c in cells} or {6}
        eps = {c["epsilon"] for c in cells} or {1e-8}
        if len(unfolds) > 1 or len(eps) > 1:
            raise KerasImportError(f"{path}: NCPs with different ode_unfolds/epsilon are not supported")
        net = DriveNet(arch, input_hw, wirings, unfolds.pop(), eps.pop())

        convs = [m for m in net.trunk if isinstance(m, torch.nn.Conv2d)]
        linears = [net.features] + ([m for m in net.head if isinstance(m, torch.nn.Linear)] if net.head else [])
        # the trunk's output shape, to reorder the first dense kernel from (H, W, C) to (C, H, W)
        with torch.no_grad():
            _, c, h, w = net.trunk(torch.zeros(1, 3, *input_hw)).shape
        sd = {}
        conv_i = dense_i = rnn_i = 0
        for layer in layers:
            kind, name = layer["class_name"], layer["config"]["name"]
            if kind == "Conv2D":
                wt = _layer_weights(f, name)
                sd[convs[conv_i]] = (wt["kernel"].transpose(3, 2, 0, 1), wt["bias"])
                conv_i += 1
            elif kind == "Dense":
                wt = _layer_weights(f, name)
                k = wt["kernel"]
                if dense_i == 0:
                    k = k.reshape(h, w, c, -1).transpose(2, 0, 1, 3).reshape(c * h * w, -1)
                sd[linears[dense_i]] = (k.T, wt["bias"])
                dense_i += 1
            elif kind == "RNN":
                cell = net.ncps[rnn_i]
                for pname, value in _layer_weights(f, name).items():
                    getattr(cell, pname).data.copy_(torch.from_numpy(value))
                rnn_i += 1
        if conv_i != len(convs) or dense_i != len(linears) or rnn_i != len(net.ncps):
            raise KerasImportError(f"{path}: layer count does not match {arch}")
        for mod, (weight, bias) in sd.items():
            mod.weight.data.copy_(torch.from_numpy(np.ascontiguousarray(weight)))
            mod.bias.data.copy_(torch.from_numpy(bias))
        provenance = {
            "source": "keras-h5",
            "file": path.name,
            "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "keras_version": str(f.attrs.get("keras_version", "")),
            "note": "the authors' checkpoint, trained one frame at a time from a zero state",
        }
    return net.eval(), provenance
