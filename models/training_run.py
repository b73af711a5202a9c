"""What a training run is, apart from how it trains: its configuration, its output files, the
model it starts from, the collapse check and the loss plot. bidil-train's end-to-end trainer
(models.train) and the two-stage NCP trainer (models.train_ncps) both build on it."""

from __future__ import annotations

import csv
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from models.checkpoint import load_model, read_record
from models.dataset import DEFAULT_COMMA_SCALE_DEG
from models.nets import DriveNet
from models.preprocess import PAPER_TOP_ROW, UDACITY_YUV, is_udacity, udacity_yuv
from models.recovery import HEADING_DEG

MODES = ("frame", "sequence")
PRECISIONS = ("fp32", "bf16", "auto")
COLLAPSED = 0.95  # a run whose best validation MSE is above this share of always-0's learned nothing


@dataclass
class TrainConfig:
    logs: list[str]
    arch: str
    out: str
    mode: str = "frame"
    seq_len: int = 16
    stride: int = 1
    carry: int = 1
    epochs: int = 10
    batch: int = 40
    lr: float = 1e-4
    val_frac: float = 0.2
    seed: int = 0
    device: str = "auto"
    augment_p: float = 0.6
    workers: int = 0
    resume: bool = False
    force: bool = False
    comma_scale_deg: float = DEFAULT_COMMA_SCALE_DEG
    precision: str = "fp32"
    max_items: int = 0        # training items per epoch, a fresh random subset each epoch (0: all)
    smooth_s: float = 0.0     # centred moving average of the training labels over this many seconds
    recovery: bool = False    # frame mode: view-synthesis recovery samples (models.recovery)
    recovery_mph: float = 0.0  # --recovery: the labels return to the path in their time at this speed, mph
                               # (0: each row's recorded speed)
    recovery_heading_deg: float = HEADING_DEG  # --recovery: the synthesised views' heading errors, +- degrees
    crop_top: int = PAPER_TOP_ROW  # the Udacity frames' crop starts at this row of 160 (models.preprocess.udacity_yuv)
    clahe: float = 0.0        # the Udacity frames' Y equalised tile by tile at this contrast limit (0: not; models.preprocess.udacity_yuv)
    bins: int = 0             # > 1: the head predicts this many steering bins (models.nets), not the mean
    readout: str = "mean"     # --bins: "mean" or "mode", how the bins become steering
    balance: float = 0.0      # draw items with weight count(|label| bin)^-balance (0: uniform; 1: a flat histogram)
    log_weights: dict = field(default_factory=dict)  # a log or --on-policy drive (as given) -> how often each of its
                                                      # items is drawn, relative to the others' 1 (with replacement)
    on_policy: list[str] = field(default_factory=list)  # logs of frames a model reached closed loop, with
                                                         # their return-to-path labels (DAgger, recordings.dagger):
                                                         # trained on in full, as labelled, never validated
    init: str = ""            # a model file to start from (same architecture), e.g. a frame-mode twin
    freeze_trunk: bool = False  # with --init and sequence mode: train only the NCPs (models.train_ncps)
    feature_dropout: float | None = None  # --freeze-trunk: dropout on the trunk output (None: the trunk's own)
    camera_noise: str = ""    # a share of the runs read frames perturbed so (models.perturb, e.g. gaussian:0.1)
    brightness_shift: float = 0.0  # augmented frames' brightness also shifted by up to +- this fraction of full scale
    colour_gain: float = 0.0  # augmented frames' R, G and B each scaled by U(1 - this, 1 + this)
    cast_shadow: float = 0.0  # the share of augmented frames' shadows cast as blobs (models.augment.cast_mask)
    min_tau: float = 0.0      # --freeze-trunk: floor on every LTC neuron's leak time constant cm/gleak, seconds
                              # (the control, which counts frames, at the nominal frame period; 0: none)
    max_frame_step: int = 2   # --freeze-trunk: runs at a lower rate take every k-th frame, k from 2 to this
    keep_init: bool = True    # --freeze-trunk: the init's NCPs stay where no epoch beats them on validation
                              # (False: the best epoch even so)
    ncp_scale: float = 1.0    # --freeze-trunk: fresh NCPs with this many times the inter and command neurons
                              # (1: the init's own NCPs)
    distill: float = 0.0      # --freeze-trunk: the share of the loss fitted to --teacher's steering (0: none)
    teacher: str = ""         # --freeze-trunk --distill: the frame model (the stage's twin) whose steering it fits
    progress: bool = True
    progress_label: str = ""  # the progress bar's name (default "train"): one bar for the run, with its ETA
    extra: dict = field(default_factory=dict)  # more provenance for the model file (e.g. the data's origin)


def native_bf16(device_type: str) -> bool:
    """Whether `device_type` computes bfloat16 natively: a GPU that supports it, or a CPU with
    AMX or AVX512-BF16 (elsewhere torch emulates it on the CPU: 6.6 times slower than fp32 in
    tests/bench_train.py on this project's AMD machine)."""
    if device_type == "cuda":
        return torch.cuda.is_bf16_supported()
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def resolve_precision(precision: str, device_type: str) -> str:
    """--precision auto -> bf16 where it is native, else fp32; bf16 asked where it is emulated
    is kept, with a warning."""
    if precision not in PRECISIONS:
        raise ValueError(f"--precision must be one of {PRECISIONS}")
    native = native_bf16(device_type)
    if precision == "auto":
        return "bf16" if native else "fp32"
    if precision == "bf16" and not native:
        print(f"warning: bfloat16 is emulated on this {device_type} (no AMX or AVX512-BF16): training will be several "
              "times slower than fp32; --precision auto picks fp32 here", file=sys.stderr)
    return precision


def paths_for(out: Path) -> dict[str, Path]:
    stem = out.with_suffix("")
    return {"metrics": Path(f"{stem}.metrics.csv"), "plot": Path(f"{stem}.loss.png"),
            "resume": Path(f"{stem}.resume.pt")}


def restart_flags(out: Path) -> dict[str, bool]:
    """TrainConfig's resume and force for a run into `out` that an experiment may have started
    before: one stopped part way (its resume file there) goes on; a model file without one is
    trained again."""
    resume = out.exists() and paths_for(out)["resume"].exists()
    return {"resume": resume, "force": out.exists() and not resume}


def udacity_spec(crop_top: int = PAPER_TOP_ROW, init: str = "", clahe: bool | float = False) -> dict:
    """How a run preprocesses Udacity frames: with --crop-top's crop (and --clahe's equalisation),
    or, from an --init, as the init was fed (a model is always fed the way it was trained; a
    --crop-top or --clahe that differs is refused)."""
    spec = udacity_yuv(crop_top, clahe)
    if not init:
        return spec
    held = read_record(init)["preprocess"]
    if not is_udacity(held):
        return UDACITY_YUV  # a comma.ai model: its own recordings say how they are fed
    if crop_top != PAPER_TOP_ROW and held != spec:
        raise ValueError(f"--crop-top {crop_top}: --init {init} was trained on the crop from row {held['rows'][0]}")
    if clahe and held != spec:
        raise ValueError(f"--clahe: --init {init} was trained without it or at another limit ({held['name']})")
    return held


def initial_net(path: str, arch: str, spec: dict, time_unit: str, dt_s: float) -> DriveNet:
    """The network of model file `path`, to train on from there.

    A frame-mode model (time unit "frame": dt 1.0 per frame) that starts sequence training (time
    unit "second") has every LTC's membrane capacitance scaled by the frame period `dt_s`
    (seconds): the ODE sees cm / dt, so at the nominal frame rate each step is unchanged, and at
    other rates the elapsed time counts as it should.
    """
    net, rec = load_model(path)
    if rec["arch"] != arch:
        raise ValueError(f"--init {path} is a {rec['arch']} model, not {arch}")
    if rec["preprocess"]["name"] != spec["name"]:
        raise ValueError(f"--init {path} preprocesses frames differently from this data: {rec['preprocess']} vs {spec}")
    if rec["time_unit"] == "frame" and time_unit == "second":
        with torch.no_grad():
            for cell in net.ncps:
                cell.cm.mul_(dt_s)
    elif rec["time_unit"] != time_unit:
        raise ValueError(f"--init {path} counts time in {rec['time_unit']}s; this run counts {time_unit}s")
    return net.train()


def init_provenance(path: str) -> dict:
    rec = read_record(path)
    return {"file": str(path), "time_unit": rec["time_unit"], "provenance": rec.get("provenance", {})}


def zero_mse(segs: list) -> float:
    """The MSE of always predicting 0 over the segments' frames (their raw labels)."""
    n = sum(len(s) for s in segs)
    return sum(float(np.sum(s.recording.steering[s.lo:s.hi].astype(np.float64) ** 2)) for s in segs) / max(1, n)


def collapsed(path: str | Path, val_zero_mse: float | None = None) -> bool:
    """Whether the model file's run learned nothing: best validation MSE near always predicting 0
    (`val_zero_mse`, for files written before bidil-train recorded it)."""
    m = read_record(path)["metrics"]
    zero = m.get("val_mse_zero", val_zero_mse)
    return zero is not None and m["val_mse"] >= COLLAPSED * zero


def epochs_done(out: Path) -> int:
    """The epochs a training run to model file `out` has finished: the rows of its metrics file,
    which bidil-train and the NCP stage rewrite after every epoch (0 when there is none). The
    model file alone says nothing: both write the best epoch so far, the NCP stage its start."""
    metrics = paths_for(out)["metrics"]
    if not (out.exists() and metrics.exists()):
        return 0
    with open(metrics, newline="") as f:
        return sum(1 for _ in csv.DictReader(f))


def write_metrics(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def plot_losses(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=100)
    epochs = [r["epoch"] for r in rows]
    ax.plot(epochs, [r["train_mse"] for r in rows], "o-", label="train (augmented)")
    ax.plot(epochs, [r["val_mse"] for r in rows], "s-", label="validation")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (normalised steering)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
