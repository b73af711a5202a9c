"""The stateful step as an ONNX graph, and the onnxruntime backend that serves it.

    bidil-export MODEL.pt -o MODEL.onnx

The graph is exactly what a drive needs per frame, ``(frame, dt, state...) -> (steering,
next_state...)``:

- ``frame``: uint8 (1, H, W, 3), the camera frame after ``models.preprocess`` (the crop, resize
  and colour space named by the ``preprocess`` spec in the metadata; one implementation serves
  both backends);
- ``dt``: float32 (1,), time since the previous frame in the model's time unit (metadata
  ``time_unit``: 1.0 per frame for "frame" models, seconds for "second" models);
- ``state_i`` / ``next_state_i``: float32 (1, units_i), one LTC state per NCP (none for cnn);
- ``steering``: float32 (1,), normalised [-1, 1] (the simulator's 25 degrees at 1).

The metadata key ``bidil_record`` holds the model file's dict without its weights, as JSON:
architecture, preprocessing spec, time unit, nominal frame period, the wiring adjacency
matrices and provenance. onnxruntime is optional (``pip install 'bidil-drive[onnx]'``).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import logging
import os
import warnings
from pathlib import Path

import numpy as np
import torch

from models.checkpoint import ModelFileError, load_model
from models.nets import DriveNet, State

META_KEY = "bidil_record"
OPSET = 18


class StatefulStep(torch.nn.Module):
    """DriveNet.step with the state as separate tensors: what the ONNX graph computes."""

    def __init__(self, net: DriveNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, frame: torch.Tensor, dt: torch.Tensor, *state: torch.Tensor):
        y, new_state = self.net.step(frame, state if state else None, dt)
        return (y, *new_state)


def io_names(net: DriveNet) -> tuple[list[str], list[str]]:
    n = len(net.ncps)
    return ["frame", "dt", *(f"state_{i}" for i in range(n))], ["steering", *(f"next_state_{i}" for i in range(n))]


def export_onnx(net: DriveNet, record: dict, path: str | os.PathLike) -> Path:
    """Write the stateful step of `net` (with `record`'s metadata) to `path`, atomically."""
    import onnx

    path = Path(path)
    net = net.to("cpu").eval()
    frame = torch.zeros(1, *net.input_hw, 3, dtype=torch.uint8)
    args = (frame, torch.ones(1), *net.initial_state(1))
    inputs, outputs = io_names(net)
    with torch.no_grad(), _quiet():
        program = torch.onnx.export(StatefulStep(net).eval(), args, input_names=inputs, output_names=outputs,
                                    dynamo=True, opset_version=OPSET, verbose=False)
    model = program.model_proto
    meta = {k: v for k, v in record.items() if k != "state_dict"}
    onnx.helper.set_model_props(model, {META_KEY: json.dumps(meta)})
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")  # two servers may export the same model at once
    onnx.save(model, tmp)
    os.replace(tmp, path)
    return path


@contextlib.contextmanager
def _quiet():
    """The exporter's warnings and log lines (torchvision absent, empty attributes, the solver's
    cache) say nothing to a user of bidil-export: silence them for the export."""
    loggers = [logging.getLogger(n) for n in ("torch.onnx", "torch._dynamo", "torch.export", "onnx_ir", "onnxscript")]
    levels = [lg.level for lg in loggers]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for lg in loggers:
            lg.setLevel(logging.ERROR)
        try:
            yield
        finally:
            for lg, level in zip(loggers, levels):
                lg.setLevel(level)


class OnnxNet:
    """An exported step in an onnxruntime session, with the parts of DriveNet's interface that
    DrivePolicy uses (arch, initial_state, step, to, eval). CPU only."""

    def __init__(self, path: str | os.PathLike, threads: int = 1) -> None:
        import onnxruntime as ort

        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        try:
            self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
            props = self.session.get_modelmeta().custom_metadata_map
            self.record = json.loads(props[META_KEY])
        except (KeyError, ValueError) as e:
            raise ModelFileError(f"{path}: not an ONNX file written by bidil-export ({type(e).__name__})") from None
        except Exception as e:  # onnxruntime raises its own exception types for unreadable files
            raise ModelFileError(f"{path}: onnxruntime cannot load it ({str(e).splitlines()[0][:160]})") from None
        self.arch = self.record["arch"]
        self.input_names = {i.name for i in self.session.get_inputs()}  # cnn's graph has no dt input
        self.state_sizes = [len(w["adjacency"]) for w in self.record["wirings"]]

    def to(self, device) -> "OnnxNet":
        if torch.device(device).type != "cpu":
            raise ValueError("the onnxruntime backend runs on the CPU; use --backend torch for cuda")
        return self

    def eval(self) -> "OnnxNet":
        return self

    def initial_state(self, batch: int = 1) -> State:
        return tuple(torch.zeros(batch, n) for n in self.state_sizes)

    def step(self, frame: torch.Tensor, state: State | None = None, dt=1.0):
        """Like DriveNet.step at batch 1: frame (1, H, W, 3) uint8 -> (steering (1,), state)."""
        state = state or self.initial_state(1)
        feeds = {"frame": frame.numpy(), "dt": np.asarray(dt, np.float32).reshape(1),
                 **{f"state_{i}": h.numpy() for i, h in enumerate(state)}}
        out = self.session.run(None, {k: v for k, v in feeds.items() if k in self.input_names})
        return torch.from_numpy(out[0]), tuple(torch.from_numpy(h) for h in out[1:])


def cached_export(model_pt: Path, net: DriveNet, record: dict, cache_dir: Path | None = None) -> Path:
    """The ONNX export of a model file (loaded as net, record), written once per distinct file
    (by content hash) under ``$XDG_CACHE_HOME/bidil-drive/onnx`` (default ~/.cache): later
    starts load it at once."""
    cache_dir = cache_dir or Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "bidil-drive" / "onnx"
    digest = hashlib.sha256(Path(model_pt).read_bytes()).hexdigest()[:16]
    out = cache_dir / f"{Path(model_pt).stem}-{digest}.onnx"
    if not out.exists():
        export_onnx(net, record, out)
    return out


def load_backend(model: Path, backend: str, device: str, threads: int = 1):
    """(net, record, backend name) for a model file (.pt) or an export (.onnx).

    backend "auto": onnxruntime on the CPU where it is installed (faster than torch at batch 1,
    quiet and loaded: docs/benchmarks.md), else torch. An .onnx file
    needs onnxruntime; "torch" with an .onnx file is an error."""
    is_onnx = Path(model).suffix == ".onnx"
    if backend == "auto":
        backend = "onnxruntime" if (is_onnx or (device == "cpu" and onnxruntime_available())) else "torch"
    if backend == "torch":
        if is_onnx:
            raise ValueError(f"{model}: an ONNX file is served with --backend onnxruntime")
        net, record = load_model(model, device)
        return net, record, "torch"
    if not onnxruntime_available():
        raise ValueError("--backend onnxruntime needs onnxruntime: pip install 'bidil-drive[onnx]'")
    if device != "cpu":
        raise ValueError("the onnxruntime backend runs on the CPU; use --backend torch with --device cuda")
    if not is_onnx:
        model = cached_export(Path(model), *load_model(model))  # a bad model file fails here, with its message
    net = OnnxNet(model, threads)
    return net, net.record, "onnxruntime"


def onnxruntime_available() -> bool:
    try:
        import onnxruntime  # noqa: F401
        import onnxscript  # noqa: F401  (the exporter's dependency)
    except ImportError:
        return False
    return True


def main(argv=None) -> None:
    from models.cli import fail

    p = argparse.ArgumentParser(prog="bidil-export", description="Export a model file's stateful step to ONNX.")
    p.add_argument("model", type=Path, help="a model file (.pt)")
    p.add_argument("-o", "--output", type=Path, required=True, help="the .onnx file to write")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    a = p.parse_args(argv)
    if a.output.exists() and not a.force:
        fail(f"{a.output} exists; pass --force to replace it")
    if not onnxruntime_available():
        fail("bidil-export needs onnx, onnxscript and onnxruntime: pip install 'bidil-drive[onnx]'")
    try:
        net, record = load_model(a.model)
    except ModelFileError as e:
        fail(str(e))
    export_onnx(net, record, a.output)
    inputs, outputs = io_names(net)
    print(f"{a.output}: {record['arch']}, inputs {', '.join(inputs)}; outputs {', '.join(outputs)}; "
          f"time unit {record['time_unit']}, preprocess {record['preprocess']}")
