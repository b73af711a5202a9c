"""bidil-train: behavioural cloning of the six networks, per frame (the paper) or as stateful sequences.

    bidil-train LOG_DIR... --arch cnn_dncp_v2 --out model.pt [--mode frame|sequence] [--epochs 10]

Adam on MSE; the best validation epoch is what `--out` holds; `<out>.metrics.csv` and
`<out>.loss.png` sit beside it, and `<out>.resume.pt` lets `--resume` continue an interrupted run.
The same command runs under ``torchrun --nproc_per_node N`` (DDP: gloo on CPU, nccl on GPU);
each rank trains on its share of the windows and only rank 0 writes files.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from tqdm import tqdm

from models.augment import check_light
from models.checkpoint import model_record, read_record, save_model
from models.dataset import (DEFAULT_COMMA_SCALE_DEG, Joined, WindowDataset, balance_weights, load_recordings,
                            nominal_dt_s, resolved, segments, smoothed, split)
from models.nets import ARCHITECTURES, READOUTS, DriveNet, check_head, fit_mse
from models.perturb import NOISE_P, parse_perturbation
from models.policy import resolve_device
from models.preprocess import CLAHE_CLIP, PAPER_TOP_ROW, spec_clahe_clip
from models.recovery import HEADING_DEG, check_ranges
from models.stage_options import add_stage_options
from models.train_ncps import train_ncps
from models.training_run import (COLLAPSED, MODES, PRECISIONS, TrainConfig, init_provenance, initial_net, paths_for,
                                 plot_losses, resolve_precision, udacity_spec, write_metrics, zero_mse)

class Ddp:
    """torchrun's environment, or a single process."""

    def __init__(self, device: str) -> None:
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        device = resolve_device(device)
        if device == "cuda":
            device = f"cuda:{self.local_rank}"
            torch.cuda.set_device(device)
        self.device = torch.device(device)
        if self.world > 1:
            dist.init_process_group("nccl" if self.device.type == "cuda" else "gloo")

    @property
    def main(self) -> bool:
        return self.rank == 0

    def sum(self, *values: float) -> list[float]:
        t = torch.tensor(values, dtype=torch.float64, device=self.device)
        if self.world > 1:
            dist.all_reduce(t)
        return t.tolist()

    def close(self) -> None:
        if self.world > 1:
            # every rank reaches this point before any tears the group down: a rank that exits
            # while another still talks to it can abort inside gloo ("terminate called ...")
            dist.barrier()
            dist.destroy_process_group()


def batches(ds: WindowDataset, batch: int, order: np.ndarray, workers: int):
    loader = torch.utils.data.DataLoader(torch.utils.data.Subset(ds, order.tolist()), batch_size=batch,
                                         shuffle=False, num_workers=workers)
    yield from loader


def evaluate_windows(net, ds: WindowDataset, batch: int, ddp: Ddp, workers: int) -> tuple[float, int]:
    """Mean squared error over this rank's share of the windows, summed over ranks."""
    net.eval()
    sq, n = 0.0, 0
    order = np.arange(ddp.rank, len(ds), ddp.world)
    with torch.no_grad():
        for x, y, dt in batches(ds, batch, order, workers):
            pred = net.steering(net(x.to(ddp.device), None, dt.to(ddp.device))[0])
            sq += float(((pred - y.to(ddp.device)) ** 2).sum())
            n += y.numel()
    sq, n = ddp.sum(sq, n)
    return (sq / n if n else float("nan")), int(n)


def train(cfg: TrainConfig) -> Path:
    """Train and return the path of the best model file."""
    if cfg.arch not in ARCHITECTURES:
        raise ValueError(f"unknown architecture {cfg.arch!r}; choose from {', '.join(ARCHITECTURES)}")
    if cfg.mode not in MODES:
        raise ValueError(f"--mode must be one of {MODES}")
    if cfg.min_tau and not cfg.freeze_trunk:
        raise ValueError("--min-tau goes with --freeze-trunk")
    if (cfg.max_frame_step != 2 or cfg.ncp_scale != 1 or cfg.distill or cfg.teacher) and not cfg.freeze_trunk:
        raise ValueError("--max-frame-step, --ncp-scale, --distill and --teacher go with --freeze-trunk")
    unknown = sorted(set(resolved(cfg.log_weights)) - {str(Path(p).resolve()) for p in [*cfg.logs, *cfg.on_policy]})
    if unknown or any(not w > 0 for w in cfg.log_weights.values()):
        raise ValueError(f"--log-weight: each needs one of the recordings and a weight > 0 ({', '.join(unknown)})")
    if (cfg.recovery_mph or cfg.recovery_heading_deg != HEADING_DEG) and (cfg.freeze_trunk or not cfg.recovery):
        raise ValueError("--recovery-mph and --recovery-heading-deg need --recovery in frame mode")
    check_ranges(cfg.recovery_mph, cfg.recovery_heading_deg)
    check_head(cfg.bins, cfg.readout)
    if cfg.bins and cfg.init:
        raise ValueError("--bins is for a network trained from scratch: an --init keeps its own head")
    if cfg.freeze_trunk:
        return train_ncps(cfg)  # it checks the light itself: recordings.stages calls it directly
    check_light(cfg.brightness_shift, cfg.colour_gain, cfg.augment_p, cfg.cast_shadow)
    noise = parse_perturbation(cfg.camera_noise) if cfg.camera_noise else None  # a bad one fails before any loading
    out = Path(cfg.out)
    files = paths_for(out)
    if out.exists() and not (cfg.resume or cfg.force):
        raise FileExistsError(f"{out} exists; pass --resume to continue or --force to replace it")
    if cfg.resume and not files["resume"].exists():
        raise FileNotFoundError(f"--resume: no {files['resume']} to resume from")
    ddp = Ddp(cfg.device)
    cfg = dataclasses.replace(cfg, precision=resolve_precision(cfg.precision, ddp.device.type))
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)

    cameras = ("center", "left", "right") if cfg.augment_p > 0 else ("center",)
    udacity = udacity_spec(cfg.crop_top, cfg.init, cfg.clahe)
    recordings = load_recordings(cfg.logs, cameras, cfg.comma_scale_deg, cfg.log_weights, udacity)
    train_segs, _ = split([smoothed(r, cfg.smooth_s) for r in recordings], cfg.val_frac)
    _, val_segs = split(recordings, cfg.val_frac)  # validation stays on the raw labels
    spec = recordings[0].spec
    if cfg.carry > 1 and cfg.mode != "sequence":
        raise ValueError("--carry needs --mode sequence")
    seq_len = cfg.seq_len if cfg.mode == "sequence" else 1
    run_len = seq_len * cfg.carry  # the frames one dataset item holds: `carry` windows back to back
    time_unit = "second" if cfg.mode == "sequence" else "frame"
    dt0 = nominal_dt_s(recordings)
    ds_train = WindowDataset(train_segs, run_len, cfg.stride, time_unit, dt0, cfg.augment_p, cfg.seed, cfg.recovery,
                             cfg.recovery_mph, cfg.recovery_heading_deg, noise, cfg.brightness_shift, cfg.colour_gain,
                             cfg.cast_shadow)
    ds_val = WindowDataset(val_segs, run_len, run_len, time_unit, dt0)
    if cfg.on_policy:  # in sequence mode, windows of the drives with their simulated dt
        drives = load_recordings(cfg.on_policy, ("center",), weights=cfg.log_weights, spec=udacity)
        if {r.spec["name"] for r in drives} != {spec["name"]}:
            raise ValueError("--on-policy drives need the recordings' preprocessing")
        ds_train = Joined([ds_train, WindowDataset([s for r in drives for s in segments(r, 0, len(r))], run_len,
                                                   cfg.stride, time_unit, dt0, seed=cfg.seed, noise=noise)])
    if len(ds_train) == 0 or len(ds_val) == 0:
        raise ValueError(f"not enough frames for {run_len}-frame windows: {len(ds_train)} train, {len(ds_val)} val")

    drawn = bool(cfg.balance or cfg.log_weights)  # weighted draws, with replacement
    weights = balance_weights(ds_train.labels(), cfg.balance, ds_train.weights()) if drawn else None
    val_zero_mse = zero_mse(val_segs)
    net = (initial_net(cfg.init, cfg.arch, spec, time_unit, dt0) if cfg.init
           else DriveNet(cfg.arch, spec["size_hw"], bins=cfg.bins, readout=cfg.readout)).to(ddp.device)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    start_epoch, best, rows = 0, math.inf, []
    if cfg.resume:
        state = torch.load(files["resume"], map_location=ddp.device, weights_only=True)
        net.load_state_dict(state["model"]["state_dict"])
        opt.load_state_dict(state["optimizer"])
        start_epoch, best, rows = state["epoch"] + 1, state["best_val"], state["metrics"]
        if "torch_rng" in state:  # dropout draws on from where the finished epoch left them: a resumed run
            torch.set_rng_state(state["torch_rng"].cpu())  # equals one that was never stopped
    model = torch.nn.parallel.DistributedDataParallel(net) if ddp.world > 1 else net
    meta = dict(preprocess=spec, time_unit=time_unit, steering=recordings[0].steering_note, nominal_dt_s=dt0,
                provenance={"source": "bidil-train", "logs": [str(p) for p in cfg.logs], "mode": cfg.mode,
                            "seq_len": seq_len, "carry": cfg.carry, "stride": cfg.stride, "epochs": cfg.epochs,
                            "batch": cfg.batch, "lr": cfg.lr,
                            "seed": cfg.seed, "augment_p": cfg.augment_p, "val_frac": cfg.val_frac,
                            "precision": cfg.precision, "max_items": cfg.max_items, "smooth_s": cfg.smooth_s,
                            "recovery": cfg.recovery, **({"balance": cfg.balance} if cfg.balance else {}),
                            **({"bins": cfg.bins, "readout": cfg.readout} if cfg.bins else {}),
                            **({"camera_noise": cfg.camera_noise, "noise_p": NOISE_P} if noise else {}),
                            **({"brightness_shift": cfg.brightness_shift} if cfg.brightness_shift else {}),
                            **({"colour_gain": cfg.colour_gain} if cfg.colour_gain else {}),
                            **({"cast_shadow": cfg.cast_shadow} if cfg.cast_shadow else {}),
                            **({"recovery_mph": cfg.recovery_mph} if cfg.recovery_mph else {}),
                            **({"recovery_heading_deg": cfg.recovery_heading_deg}
                               if cfg.recovery_heading_deg != HEADING_DEG else {}),
                            **({"crop_top": spec["rows"][0]} if spec == udacity and spec["rows"][0] != PAPER_TOP_ROW
                               else {}),
                            **({"clahe": spec_clahe_clip(spec)} if spec == udacity and spec_clahe_clip(spec) else {}),
                            **({"log_weights": cfg.log_weights} if cfg.log_weights else {}),
                            **({"on_policy": [str(p) for p in cfg.on_policy]} if cfg.on_policy else {}),
                            **({"init": init_provenance(cfg.init)} if cfg.init else {}),
                            "torch": str(torch.__version__), "world_size": ddp.world, **cfg.extra})

    if ddp.main:
        carried = f", state carried over {cfg.carry} windows" if cfg.carry > 1 else ""
        print(f"{cfg.arch} ({cfg.mode} mode, {seq_len}-frame windows{carried}): {len(ds_train)} train / "
              f"{len(ds_val)} val items from {len(recordings)} recordings, {ddp.world} process(es) on {ddp.device}, "
              f"{torch.get_num_threads()} intra-op CPU thread(s) each",
              file=sys.stderr)
    drawn_per_epoch = cfg.max_items or len(ds_train)
    per_epoch = (drawn_per_epoch if drawn else min(drawn_per_epoch, len(ds_train))) // ddp.world  # items a rank
    bar = tqdm(total=(cfg.epochs - start_epoch) * per_epoch * run_len, desc=cfg.progress_label or "train",
               unit="frame", disable=not (cfg.progress and ddp.main), file=sys.stderr, leave=False)
    for epoch in range(start_epoch, cfg.epochs):
        ds_train.set_epoch(epoch)
        rng = np.random.default_rng((cfg.seed, epoch))
        if drawn:  # large steering, or some recordings, drawn more often (with replacement)
            order = rng.choice(len(ds_train), size=cfg.max_items or len(ds_train), p=weights)
        else:
            order = rng.permutation(len(ds_train))
            if cfg.max_items:
                order = order[: cfg.max_items]  # a fresh random subset every epoch
        order = order[: len(order) // ddp.world * ddp.world][ddp.rank :: ddp.world]  # equal shares
        model.train()
        t0, seen, loss_sum = time.perf_counter(), 0, 0.0
        bar.set_description(f"{cfg.progress_label or 'train'}: epoch {epoch + 1}/{cfg.epochs}")
        for x_run, y_run, dt_run in batches(ds_train, cfg.batch, order, cfg.workers):
            state = None  # each item starts from the zero state; with --carry its windows pass it on
            for c in range(0, run_len, seq_len):  # truncated back-propagation through time
                x, y, dt = (v[:, c : c + seq_len].to(ddp.device) for v in (x_run, y_run, dt_run))
                with torch.autocast(ddp.device.type, dtype=torch.bfloat16, enabled=cfg.precision == "bf16"):
                    pred, state = model(x, state, dt)
                state = tuple(s.detach() for s in state)
                loss = net.loss(pred, y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                net.apply_weight_constraints()
                seen += y.numel()
                loss_sum += fit_mse(net, pred, y, loss) * y.numel()
                bar.update(y.numel())
                bar.set_postfix(loss=f"{loss_sum / seen:.4f}", fps=f"{seen / (time.perf_counter() - t0):.0f}")
        train_time = time.perf_counter() - t0
        loss_sum, seen = ddp.sum(loss_sum, seen)
        val_mse, _ = evaluate_windows(net, ds_val, cfg.batch, ddp, cfg.workers)
        row = {"epoch": epoch + 1, "train_mse": loss_sum / seen, "val_mse": val_mse,
               "train_frames_per_s": seen / train_time, "seconds": train_time}
        rows.append(row)
        if ddp.main:
            improved = val_mse < best
            if improved:
                best = val_mse
                save_model(out, net, overwrite=True,
                           metrics={"val_mse": best, "epoch": epoch + 1, "val_mse_zero": val_zero_mse}, **meta)
            torch.save({"epoch": epoch, "best_val": best, "metrics": rows, "optimizer": opt.state_dict(),
                        "torch_rng": torch.get_rng_state(), "model": model_record(net, **meta)}, files["resume"])
            write_metrics(files["metrics"], rows)
            tqdm.write(f"epoch {epoch + 1}/{cfg.epochs}: train MSE {row['train_mse']:.5f}, val MSE {val_mse:.5f}"
                       f"{' (best, saved)' if improved else ''}, {row['train_frames_per_s']:.0f} frames/s",
                       file=sys.stderr)
    bar.close()
    if ddp.main and best >= COLLAPSED * val_zero_mse:
        print(f"warning: the best validation MSE {best:.5f} is within {1 - COLLAPSED:.0%} of always predicting 0 "
              f"({val_zero_mse:.5f}): the network learned nothing (collapsed). Try another --seed or a lower --lr.",
              file=sys.stderr)
    if ddp.world > 1:
        check_in_sync(net, ddp)
    if ddp.main:
        plot_losses(rows, files["plot"], f"{cfg.arch}, {cfg.mode} mode")
    ddp.close()
    return out


def check_in_sync(net, ddp: Ddp) -> None:
    """Every rank must end with the same weights; rank 0 says so (DDP's gradient all-reduce)."""
    flat = torch.cat([p.detach().double().flatten() for p in net.parameters()])
    sums = [torch.zeros(2, dtype=torch.float64, device=ddp.device) for _ in range(ddp.world)]
    dist.all_gather(sums, torch.stack([flat.sum(), (flat * torch.arange(len(flat), device=flat.device)).sum()]))
    same = all(torch.allclose(s, sums[0], rtol=1e-9, atol=1e-9) for s in sums)
    if ddp.main:
        print(f"ddp: {ddp.world} ranks, parameters {'in sync' if same else 'DIFFER'}", file=sys.stderr)


def parse_log_weight(text: str) -> tuple[str, float]:
    """'LOG=W' -> (LOG, W), W > 0."""
    log, sep, w = text.rpartition("=")
    try:
        weight = float(w)
    except ValueError:
        weight = 0.0
    if not (sep and log and weight > 0):
        raise ValueError(f"--log-weight {text!r}: expected LOG=W with W > 0")
    return log, weight


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="bidil-train", fromfile_prefix_chars="@",
                                description="Train a model on Udacity recordings or comma.ai files (@LIST reads paths from a file).",
                                epilog="bidil-train LOG... --recipe default --out MODEL.pt runs every stage of the shipped "
                                       "default's recipe instead (bidil-train --recipe default -h)")
    p.add_argument("logs", nargs="+", help="recording folders, comma.ai camera/*.h5 files or comma.ai roots")
    p.add_argument("--arch", required=True, choices=list(ARCHITECTURES))
    p.add_argument("--out", required=True, help="model file to write (.pt)")
    p.add_argument("--mode", choices=MODES, default="frame",
                   help="frame: every frame from a zero state (the paper); sequence: stateful windows")
    p.add_argument("--seq-len", type=int, default=16)
    p.add_argument("--stride", type=int, default=1,
                   help="frames between the starts of consecutive training windows (default 1: every start)")
    p.add_argument("--carry", type=int, default=1,
                   help="sequence mode: carry the state through this many consecutive windows, an optimiser "
                        "step after each (truncated back-propagation through time); 1: each window from zero")
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--batch", type=int, default=40, help="windows per batch")
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--val-frac", type=float, default=0.2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    p.add_argument("--augment-p", type=float, default=0.6)
    p.add_argument("--workers", type=int, default=0, help="data-loader worker processes")
    p.add_argument("--comma-scale-deg", type=float, default=DEFAULT_COMMA_SCALE_DEG,
                   help="comma.ai steering-wheel degrees that map to steering 1.0")
    p.add_argument("--precision", choices=PRECISIONS, default="fp32",
                   help="bf16: the CNN trunk under bfloat16 autocast (the LTC stays float32); "
                        "about 1.8x faster on CPUs with AMX, and on recent GPUs, but emulated and several times "
                        "slower on CPUs without AMX or AVX512-BF16; auto: bf16 where it is native, else fp32")
    p.add_argument("--max-items", type=int, default=0, metavar="N",
                   help="train on a fresh random subset of N items (frames, or windows) each epoch (default: all)")
    p.add_argument("--smooth-s", type=float, default=0.0, metavar="SECONDS",
                   help="train on labels averaged over a centred window of this many seconds (keyboard steering "
                        "is pulses); validation and bidil-eval score the raw labels (default 0: raw)")
    p.add_argument("--balance", type=float, default=0.0, metavar="POWER",
                   help="draw each epoch's items weighted by their |steering| bin's count to the power -POWER "
                        "(0.1 wide bins; 0: uniform, the default; 1: every bin equally often), so that rare "
                        "sharp bends are learned (items drawn with replacement)")
    p.add_argument("--log-weight", action="append", default=[], metavar="LOG=W",
                   help="draw each item of LOG (one of the recordings or --on-policy drives, as given) W times as "
                        "often as the others' (repeatable; items drawn with replacement), e.g. to give a track "
                        "with few recordings its share")
    p.add_argument("--recovery", action="store_true",
                   help="frame mode: augment with views synthesised at random offsets (+-1.5 m) and headings "
                        "(+-10 degrees), labelled with the steering back to the recorded path (models/recovery.py), "
                        "instead of the side cameras' fixed correction and the pixel shift; with --freeze-trunk: "
                        "runs from the centre camera only, no fixed side-camera correction")
    p.add_argument("--recovery-mph", type=float, default=0.0, metavar="MPH",
                   help="--recovery: the labels bring the car back to the path in their 2 s at this speed, mph "
                        "(e.g. bidil-drive's set speed, 9), instead of at each row's recorded speed (default 0)")
    p.add_argument("--recovery-heading-deg", type=float, default=HEADING_DEG, metavar="DEG",
                   help=f"--recovery: the synthesised views' heading errors are drawn from +-DEG degrees "
                        f"(default {HEADING_DEG:g})")
    p.add_argument("--crop-top", type=int, default=PAPER_TOP_ROW, metavar="ROW",
                   help=f"Udacity frames: the crop starts at this row of 160 (default {PAPER_TOP_ROW}, the paper's, "
                        "at the horizon; e.g. 40 keeps the road where it climbs a hill); stored in the model file, "
                        "so the server and every --init from it crop the same")
    p.add_argument("--clahe", type=float, nargs="?", const=CLAHE_CLIP, default=0.0, metavar="LIMIT",
                   help="Udacity frames: the input's Y channel also equalised tile by tile (CLAHE, contrast limit "
                        f"LIMIT, default {CLAHE_CLIP:g}), so that the road in a cast shadow keeps its edges; stored "
                        "in the model file, as --crop-top")
    p.add_argument("--bins", type=int, default=0, metavar="K",
                   help="predict a distribution over K steering bins on [-1, 1] (soft labels, cross-entropy) "
                        "instead of the mean (default 0: one output, mean squared error)")
    p.add_argument("--readout", choices=READOUTS, default="mean",
                   help="--bins: steer by the distribution's mean, or by its mode (the most likely bin and its "
                        "neighbours); stored in the model file")
    p.add_argument("--on-policy", nargs="+", default=[], metavar="DIR",
                   help="also train on these logs of frames a model reached closed loop, as labelled (the DAgger "
                        "rounds of bidil-dagger), in full: no split, no augmentation (sequence mode: windows of "
                        "them, with the simulated dt)")
    p.add_argument("--init", default="", metavar="MODEL.pt",
                   help="start from this model file's weights (same architecture); a frame-mode model that starts "
                        "--mode sequence keeps its per-frame behaviour at the nominal frame rate")
    p.add_argument("--freeze-trunk", action="store_true",
                   help="with --mode sequence and --init: keep the CNN trunk of --init and train only the NCPs, "
                        "as recurrent networks over long runs of its features (see models/train_ncps.py)")
    p.add_argument("--feature-dropout", type=float, default=None, metavar="P",
                   help="--freeze-trunk: dropout on the frozen trunk's output while the NCPs train "
                        "(default: the trunk's own rate, 0.5, as stage one trained)")
    p.add_argument("--camera-noise", default="", metavar="KIND:X",
                   help="a share (30%%) of the training runs read perturbed by KIND:X (gaussian:0.1, blur:2, "
                        "brightness:0.2; models/perturb.py), with clean labels (--freeze-trunk: the centre camera's)")
    p.add_argument("--brightness-shift", type=float, default=0.0, metavar="DELTA",
                   help="augmented frames' brightness also shifted by U(-DELTA, DELTA) of full scale, as "
                        "bidil-eval --perturb brightness:DELTA shifts it (default 0: scaled by 0.5 to 1.5 only)")
    p.add_argument("--colour-gain", type=float, default=0.0, metavar="C",
                   help="augmented frames' R, G and B channels each also scaled by U(1-C, 1+C), so that the "
                        "road's colour moves (default 0: none). With --freeze-trunk either one gives the NCPs, "
                        "in a share --augment-p of the runs, features of centre frames lit as the frame stage's "
                        "augmentation draws it (a shadow, the brightness scaled, shifted, the channels' gains)")
    p.add_argument("--cast-shadow", type=float, default=0.0, metavar="P",
                   help="a share P of the augmented frames' shadows cast as ragged blobs over 10 to 80%% of the "
                        "frame, darkened to 0.25-0.6 and bluish, as the simulator's higher graphics qualities "
                        "draw terrain and trees, instead of one side of a line (default 0: none). With "
                        "--freeze-trunk, as --colour-gain")
    add_stage_options(p, "--freeze-trunk")
    p.add_argument("--distill", type=float, default=0.0, metavar="W",
                   help="--freeze-trunk: fit each frame's steering W of the way to what --teacher steers on it from "
                        "the zero state, 1 - W to the label (default 0: the labels only)")
    p.add_argument("--teacher", default="", metavar="TWIN.pt",
                   help="--distill: the frame model whose steering the NCPs also fit; it must have --init's CNN "
                        "(the stage's DAgger twin, or --init itself)")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    a = vars(p.parse_args(argv))
    try:
        if not 0 < a["val_frac"] < 1:
            raise ValueError("--val-frac must be in (0, 1)")
        if min(a["seq_len"], a["stride"], a["carry"], a["epochs"], a["batch"]) < 1:
            raise ValueError("--seq-len, --stride, --carry, --epochs and --batch must be >= 1")
        if a["max_items"] < 0 or a["smooth_s"] < 0 or a["balance"] < 0:
            raise ValueError("--max-items, --smooth-s and --balance must be >= 0")
        a["log_weights"] = dict(parse_log_weight(x) for x in a.pop("log_weight"))
        out = train(TrainConfig(**a))
    except (ValueError, FileExistsError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2)
    if int(os.environ.get("RANK", "0")) == 0:
        rec = read_record(out)
        print(f"{out}: best val MSE {rec['metrics']['val_mse']:.5f} at epoch {rec['metrics']['epoch']}")


if __name__ == "__main__":
    main()
