"""Stage two of a stateful model: the NCPs of a frame-trained net retrained over whole drives.

    bidil-train LOG_DIR... --arch cnn_dncp_v2 --mode sequence --init frame_twin.pt --freeze-trunk \\
                --seq-len 32 --carry 16 --out stateful.pt

Stage one (``--mode frame``) learns the CNN trunk one frame at a time, which generalises to other
drivers. Trained end to end on windows instead, the trunk saw a few hundred correlated samples per
epoch and the LTCs learned to ignore it (docs/training.md). Here the trunk is frozen: its
output is computed once for every frame of every camera, mirrored and not (the augmentations
that change the label; left camera +0.2, right -0.2, a mirror negates), with the trunk's own
dropout applied to it in training as stage one did, and only the NCPs train,
as recurrent networks, on runs of ``seq_len * carry`` frames with the state carried between
windows (truncated back-propagation through time) and the real dt in seconds. A share of runs
(``RATE_P``) takes every 2nd frame, so the LTCs also learn at half the frame rate, as a slow
simulator sends frames. The best epoch is chosen the way the model drives: the state kept
through each whole validation segment, scored against the raw labels.

``--on-policy`` adds drives a model made closed loop (bidil-dagger's logs: the centre camera,
return-to-path labels, the simulated time) to the training runs, in full and as labelled, so
the NCPs learn on the views and the dt they meet when driving. With ``--recovery`` (the recipe
of a trunk trained on synthesised views) the side cameras' fixed correction is left out: runs
come from the centre camera and the drives.

``--camera-noise KIND:X`` (models/perturb.py) computes the trunk's output a second time for the
centre camera of every frame, perturbed (seeded), and a share of runs (``NOISE_P``) reads
those: the NCPs learn what a noisy camera does to the features they integrate, with the clean
labels.

``--brightness-shift`` and ``--colour-gain`` (the frame stage's light, models/augment.py) compute it
a second time for the centre camera lit as the frame stage's augmentation draws it
(augment.draw_light: a shadow, the brightness scaled, then shifted and each channel's gain
drawn, one draw every ``LIGHT_BLOCK`` frames so that a run mostly sees one light), and a share
``--augment-p`` of the runs reads those. Over the colour recipe's DAgger model it did not keep the
bidil-sim cells the stage loses (docs/state.md).

``--max-frame-step K`` widens the dt range: the share of runs that skip frames (``RATE_P``) take
every k-th frame, k drawn from 2 to K (default 2), so the LTCs learn at down to 1/K of the frame
rate. ``--ncp-scale F`` trains fresh NCPs with F times the architecture's inter and command neurons
(models.nets.scaled_wirings) over the init's frozen trunk, in place of the init's own NCPs (an
init that has NCPs of that size, a stage's earlier round, keeps its own).

``--min-tau S`` keeps every neuron's leak time constant (cm / gleak) at least S seconds, from the
first step on. Trained freely, the stage drives 18 to 41% of the neurons' cm to zero (the shipped
default and the fold models of 9486e9d, 2026-12-17; its control none), and a neuron without
capacitance holds nothing from one frame to the next.

``--distill W --teacher TWIN.pt`` fits each run's steering to a blend: (1 - W) of the loss to the
labels and W of the loss to what the frame model TWIN.pt (the DAgger twin the stage starts from,
its trunk and features the same) steers on the same frame from the zero state. The twin holds
bidil-sim's roads the stage loses at some training seeds; at W = 0.5 over the colour recipe the
stage still lost them (seeds 0 and 2, docs/state.md).
"""

from __future__ import annotations

import hashlib
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from models.augment import Augmentation, check_light, draw_light
from models.checkpoint import load_model, read_record, save_model
from models.dataset import Recording, Segment, elapsed_dt, load_recordings, nominal_dt_s, segments, smoothed, split
from models.nets import DriveNet, fit_mse, scaled_wirings
from models.perturb import NOISE_P, Perturbation, parse_perturbation
from models.preprocess import preprocess
from models.stage_options import check_stage_options
from models.training_run import initial_net, paths_for, plot_losses, udacity_spec, write_metrics

CAMERA_P = {"center": 0.6, "left": 0.2, "right": 0.2}  # as frame-mode augmentation draws them
MIRROR_P = 0.3
RATE_P = 0.25  # share of runs at every 2nd frame (dt doubled)
NOISY = "center+noise"  # the bank's camera name for those
LIT = "center+light"  # the bank's camera name for the frames lit as the frame stage's augmentation
LIGHT_BLOCK = 64  # frames of a recording that share one draw of that light (a run is seq_len x carry)
STAGE_SOURCE = "bidil-train --freeze-trunk"  # a stage's provenance source; its init is the frame twin


@torch.no_grad()
def feature_bank(net: DriveNet, rec: Recording, batch: int = 256, noise: Perturbation | None = None,
                 seed: int = 0, light: tuple[float, float, float] | None = None) -> dict[tuple[str, bool], np.ndarray]:
    """The frozen trunk's output (N, flat) float16 for every row, per (camera, mirrored), in eval
    mode (before the trunk's closing dropout and the dense features layer), so that training can
    drop out as stage one did (`features`). With `noise`, also the centre camera's frames
    perturbed by it (camera NOISY), the noise drawn from `seed`. With `light` (brightness_shift,
    colour_gain, cast_shadow), also the centre camera's frames lit by augment.draw_light, a draw every
    LIGHT_BLOCK rows (camera LIT), drawn from `seed`."""
    net.eval()
    out = {}
    rng = np.random.default_rng(seed)
    views = [(c, frames, None) for c, frames in rec.cameras.items()]  # (camera, frames, (row, frame) -> frame seen)
    if "center" in rec.cameras and noise is not None:
        views.append((NOISY, rec.cameras["center"], lambda row, frame: noise.apply(frame, rng)))
    if "center" in rec.cameras and light is not None:
        lit_rng = np.random.default_rng([seed, 1])
        lights = [draw_light(lit_rng, *light) for _ in range(0, len(rec), LIGHT_BLOCK)]
        views.append((LIT, rec.cameras["center"], lambda row, frame: lights[row // LIGHT_BLOCK].apply(frame)))
    for camera, frames, seen in views:
        parts = {False: [], True: []}
        for lo in range(0, len(rec), batch):
            raw = [frames[int(i)] for i in rec.frame_index[lo:lo + batch]]
            if seen is not None:
                raw = [seen(lo + k, np.asarray(f)) for k, f in enumerate(raw)]
            x = np.stack([preprocess(f, rec.spec, np.uint8) for f in raw])
            x = torch.from_numpy(x)
            for mirrored, view in ((False, x), (True, x.flip(2))):  # mirrored: the crop and resize are symmetric
                parts[mirrored].append(net.trunk_output(view).to(torch.float16).numpy())
        for mirrored, chunks in parts.items():
            out[(camera, mirrored)] = np.concatenate(chunks)
    return out


def trunk_digest(net: DriveNet) -> str:
    """A digest of the trunk's weights: what a feature bank depends on besides the frames. A
    stage that starts from an earlier stage's output (same frozen trunk) finds its banks."""
    h = hashlib.sha1()
    for name, t in net.trunk.state_dict().items():
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def trunk_dropout(net: DriveNet) -> float:
    """The rate of the dropout that closes the trunk (0 if there is none)."""
    last = net.trunk[-1]
    return float(last.p) if isinstance(last, torch.nn.Dropout) else 0.0


def features(net: DriveNet, h: torch.Tensor, dropout: float = 0.0) -> torch.Tensor:
    """Trunk output (..., flat) -> the 100 features the NCPs read, with `dropout` on the trunk
    output first (training), as DriveNet.encode computes them (in eval mode, without)."""
    h = h.to(torch.float32)
    if dropout:
        h = torch.nn.functional.dropout(h, dropout)
    return torch.relu(net.features(h))


def distill_teacher(path: str, net: DriveNet) -> DriveNet:
    """The frame model whose steering a stage also fits (--teacher): it must read the frozen trunk
    and the features of `net`, so that one feature bank serves both."""
    teacher, record = load_model(path)
    if record.get("time_unit") != "frame":
        raise ValueError(f"--teacher {path} keeps a state: it must be a frame model (the stage's DAgger twin)")
    same = trunk_digest(teacher) == trunk_digest(net) and all(
        torch.equal(a, b) for a, b in zip(teacher.features.state_dict().values(), net.features.state_dict().values()))
    if not same:
        raise ValueError(f"--teacher {path} reads another CNN than --init: it must be the model the stage starts from "
                         "or one with its trunk")
    return teacher.eval()


class FeatureRuns:
    """Random runs of `length` steps through the training segments' features, a fresh draw each time."""

    def __init__(self, segs: list[tuple[Segment, dict]], length: int, nominal_dt: float, seed: int,
                 side_cameras: bool = True, max_step: int = 2, light_p: float = 0.0) -> None:
        self.segs = [(s, bank) for s, bank in segs if len(s) >= length]
        self.side_cameras, self.max_step, self.light_p = side_cameras, max_step, light_p
        if not self.segs:
            raise ValueError(f"no training segment holds {length} frames; lower --seq-len or --carry")
        self.length, self.nominal_dt = length, nominal_dt
        weights = np.array([(len(s) - length + 1) * s.recording.weight for s, _ in self.segs], np.float64)
        self.weights = weights / weights.sum()
        self.rng = np.random.default_rng(seed)

    def draw(self, count: int):
        """(trunk outputs (count, length, flat), labels (count, length), dt (count, length) seconds)."""
        xs, ys, dts = [], [], []
        for _ in range(count):
            seg, bank = self.segs[self.rng.choice(len(self.segs), p=self.weights)]
            every = 1
            if self.rng.random() < RATE_P:  # a run at a lower rate: every k-th frame, k in 2..max_step
                k = 2 if self.max_step == 2 else int(self.rng.integers(2, self.max_step + 1))
                every = k if len(seg) >= k * self.length else 1
            start = int(self.rng.integers(seg.lo, seg.hi - self.length * every + 1))
            rows = np.arange(start, start + self.length * every, every)
            cameras = [c for c in CAMERA_P if (c, False) in bank and (self.side_cameras or c == "center")]
            p = np.array([CAMERA_P[c] for c in cameras])
            camera = str(self.rng.choice(cameras, p=p / p.sum()))
            mirrored = bool(self.rng.random() < MIRROR_P)
            noisy = camera == "center" and (NOISY, False) in bank and self.rng.random() < NOISE_P
            lit = not noisy and camera == "center" and (LIT, False) in bank and self.rng.random() < self.light_p
            xs.append(bank[(NOISY if noisy else LIT if lit else camera, mirrored)][rows])
            steering = Augmentation(camera=camera, flip=mirrored).steering(seg.recording.steering[rows])
            ys.append(np.clip(steering, -1.0, 1.0).astype(np.float32))  # as WindowDataset labels
            dts.append(elapsed_dt(seg.recording.t[rows], self.nominal_dt))
        return tuple(torch.from_numpy(np.stack(v)) for v in (xs, ys, dts))


@torch.no_grad()
def whole_segment_mse(net: DriveNet, segs: list[tuple[Segment, dict]], nominal_dt: float, stateful: bool) -> float:
    """MSE with the state kept through each whole segment, or every frame from the zero state
    (`stateful` False, dt 1 frame); centre camera, raw labels."""
    sq, n = 0.0, 0
    for seg, bank in segs:
        rows = np.arange(seg.lo, seg.hi)
        x = features(net, torch.from_numpy(bank[("center", False)][rows])[None])
        dt = torch.from_numpy(elapsed_dt(seg.recording.t[rows], nominal_dt))[None]
        if not stateful:
            x, dt = x.reshape(-1, 1, x.shape[-1]), 1.0
        pred = net.steering(net.decide(x, None, dt)[0])
        sq += float(((pred.reshape(-1).numpy() - seg.recording.steering[rows]) ** 2).sum())
        n += len(rows)
    return sq / n if n else float("nan")


def with_fresh_ncps(net: DriveNet, wirings: list, dt_s: float | None) -> DriveNet:
    """`net`'s trunk and features layer under fresh NCPs of `wirings` (drawn from torch's
    generator); with `dt_s` (a stateful stage, in seconds) their capacitance scaled by the frame
    period, as initial_net converts a frame model's."""
    wide = DriveNet(net.arch, net.input_hw, wirings, net.ncps[0].ode_unfolds, net.ncps[0].epsilon, net.bins, net.readout)
    wide.trunk.load_state_dict(net.trunk.state_dict())
    wide.features.load_state_dict(net.features.state_dict())
    if dt_s is not None:
        with torch.no_grad():
            for cell in wide.ncps:
                cell.cm.mul_(dt_s)
    return wide.train()


def train_ncps(cfg, feature_cache: dict | None = None) -> Path:
    """Train the NCPs of `cfg.init` (trunk frozen) as a stateful RNN; write the best epoch to cfg.out.

    With ``cfg.mode == "frame"`` it is the control: the same runs, frames and optimiser steps, but
    every frame from the zero state with dt 1 frame, as frame mode trains. `feature_cache` (a dict
    the caller keeps) holds the features between calls with the same trunk (an --init, or a model
    trained from it by this stage) and logs.
    """
    if not cfg.init:
        raise ValueError("--freeze-trunk needs --init MODEL.pt (a frame-mode model)")
    check_stage_options(cfg.min_tau, cfg.max_frame_step, cfg.ncp_scale)
    check_light(cfg.brightness_shift, cfg.colour_gain, cfg.augment_p, cfg.cast_shadow)
    if not 0 <= cfg.distill <= 1 or bool(cfg.distill) != bool(cfg.teacher):
        raise ValueError("--distill W (from 0 to 1) and --teacher TWIN.pt go together")
    stateful = cfg.mode == "sequence"
    time_unit = "second" if stateful else "frame"
    out = Path(cfg.out)
    if out.exists() and not cfg.force:
        raise FileExistsError(f"{out} exists; pass --force to replace it")
    noise = parse_perturbation(cfg.camera_noise) if cfg.camera_noise else None
    light = ((cfg.brightness_shift, cfg.colour_gain, cfg.cast_shadow)
             if cfg.brightness_shift or cfg.colour_gain or cfg.cast_shadow else None)
    torch.manual_seed(cfg.seed)
    cameras = ("center",) if cfg.recovery else ("center", "left", "right")
    udacity = udacity_spec(cfg.crop_top, cfg.init)  # the init's crop: the trunk reads what it was trained on
    recordings = load_recordings(cfg.logs, cameras, cfg.comma_scale_deg, cfg.log_weights, udacity)
    spec, dt0 = recordings[0].spec, nominal_dt_s(recordings)
    drives = load_recordings(cfg.on_policy, ("center",), weights=cfg.log_weights, spec=udacity) if cfg.on_policy else []
    if any(r.spec["name"] != spec["name"] for r in drives):
        raise ValueError("--on-policy drives need the recordings' preprocessing")
    net = initial_net(cfg.init, cfg.arch, spec, time_unit, dt0)
    if not net.ncps:
        raise ValueError("--freeze-trunk trains NCPs; the cnn architecture has none")
    wide = scaled_wirings(cfg.arch, cfg.ncp_scale, bins=net.bins) if cfg.ncp_scale != 1 else None
    if wide and [w.units for w in net.wirings] != [w.units for w in wide]:  # a later round keeps its own
        net = with_fresh_ncps(net, wide, dt0 if stateful else None)
    min_tau = cfg.min_tau if stateful else cfg.min_tau / dt0  # seconds; the control counts frames
    net.apply_weight_constraints(min_tau)  # the floor holds from the first step
    teacher = distill_teacher(cfg.teacher, net) if cfg.distill else None
    t0 = time.perf_counter()
    cache = {} if feature_cache is None else feature_cache
    trunk, banks = trunk_digest(net), []
    for k, (path, r) in enumerate(zip(tqdm([*cfg.logs, *cfg.on_policy], desc="trunk features", unit="recording",
                                           file=sys.stderr, disable=not cfg.progress), [*recordings, *drives])):
        noise_seed = (cfg.seed * 1000 + k) if noise or light else 0
        key = (trunk, str(path), cfg.camera_noise, light, noise_seed)
        if key not in cache:
            cache[key] = feature_bank(net, r, noise=noise, seed=noise_seed, light=light)
        banks.append(cache[key])
    feature_s = time.perf_counter() - t0
    banks, drive_banks = banks[:len(recordings)], banks[len(recordings):]
    train_segs = [(s, bank) for r, bank in zip(recordings, banks)
                  for s in split([smoothed(r, cfg.smooth_s)], cfg.val_frac)[0]]
    train_segs += [(s, bank) for r, bank in zip(drives, drive_banks) for s in segments(r, 0, len(r))]  # as labelled
    val_segs = [(s, bank) for r, bank in zip(recordings, banks) for s in split([r], cfg.val_frac)[1]]  # raw labels
    run_len = cfg.seq_len * cfg.carry
    runs = FeatureRuns(train_segs, run_len, dt0, cfg.seed, side_cameras=not cfg.recovery, max_step=cfg.max_frame_step,
                       light_p=cfg.augment_p if light else 0.0)
    train_frames = sum(len(s) for s, _ in train_segs)
    per_epoch = cfg.max_items or max(1, train_frames // run_len)
    params = [p for cell in net.ncps for p in cell.parameters()]
    for p in net.parameters():
        p.requires_grad_(False)
    for p in params:
        p.requires_grad_(True)
    opt = torch.optim.Adam(params, lr=cfg.lr)
    dropout = trunk_dropout(net) if cfg.feature_dropout is None else cfg.feature_dropout
    init_rec = read_record(cfg.init)
    meta = dict(preprocess=spec, time_unit=time_unit, steering=recordings[0].steering_note, nominal_dt_s=dt0,
                provenance={"source": STAGE_SOURCE, "logs": [str(p) for p in cfg.logs],
                            "init": {"file": str(cfg.init), "provenance": init_rec.get("provenance", {})},
                            "mode": cfg.mode, "seq_len": cfg.seq_len, "carry": cfg.carry, "epochs": cfg.epochs,
                            "batch": cfg.batch, "lr": cfg.lr, "seed": cfg.seed, "runs_per_epoch": per_epoch,
                            "camera_p": CAMERA_P if not cfg.recovery else {"center": 1.0}, "mirror_p": MIRROR_P,
                            "rate_p": RATE_P, "max_frame_step": cfg.max_frame_step, "recovery": cfg.recovery,
                            **({"ncp_scale": cfg.ncp_scale} if cfg.ncp_scale != 1 else {}),
                            **({"on_policy": [str(p) for p in cfg.on_policy]} if cfg.on_policy else {}),
                            **({"log_weights": cfg.log_weights} if cfg.log_weights else {}),
                            "feature_dropout": dropout,
                            **({"camera_noise": cfg.camera_noise, "noise_p": NOISE_P} if noise else {}),
                            **({"brightness_shift": cfg.brightness_shift, "colour_gain": cfg.colour_gain,
                                "light_p": cfg.augment_p, "light_block": LIGHT_BLOCK} if light else {}),
                            **({"cast_shadow": cfg.cast_shadow} if cfg.cast_shadow else {}),
                            **({"min_tau_s": cfg.min_tau} if cfg.min_tau else {}),
                            **({"distill": cfg.distill, "teacher": str(cfg.teacher)} if teacher else {}),
                            **({} if cfg.keep_init else {"keep_init": False}),
                            "val_frac": cfg.val_frac, "smooth_s": cfg.smooth_s, "torch": str(torch.__version__),
                            **cfg.extra})
    before = whole_segment_mse(net, val_segs, dt0, stateful)
    best = before if cfg.keep_init else math.inf  # keep_init False: an epoch replaces the init, better or not
    how = "state carried" if stateful else "every frame from zero"
    print(f"{cfg.arch} NCPs over a frozen trunk ({how}): trunk output of {len(recordings)} recordings in "
          f"{feature_s:.0f} s; {per_epoch} runs of {run_len} frames per epoch; validation MSE before: {before:.5f}",
          file=sys.stderr)
    save_model(out, net, overwrite=True, metrics={"val_mse": before, "epoch": 0}, **meta)
    rows = []
    bar = tqdm(total=cfg.epochs * per_epoch * run_len, unit="frame", disable=not cfg.progress, file=sys.stderr,
               leave=False)  # one bar for the stage, with its ETA
    for epoch in range(cfg.epochs):
        net.train()
        t1, seen, loss_sum = time.perf_counter(), 0, 0.0
        bar.set_description(f"{cfg.progress_label or 'NCPs'}: epoch {epoch + 1}/{cfg.epochs}")
        for b in range(0, per_epoch, cfg.batch):
            x_run, y_run, dt_run = runs.draw(min(cfg.batch, per_epoch - b))
            state = None
            for c in range(0, run_len, cfg.seq_len):
                x, y, dt = (v[:, c:c + cfg.seq_len] for v in (x_run, y_run, dt_run))
                with torch.no_grad():
                    if teacher is not None:  # what the twin steers on each frame, from zero, without dropout
                        f = features(teacher, x)
                        taught = teacher.steering(teacher.decide(f.reshape(-1, 1, f.shape[-1]), None, 1.0)[0])
                        taught = taught.reshape(y.shape)
                    x = features(net, x, dropout)
                if stateful:
                    pred, state = net.decide(x, state, dt)
                    state = tuple(s.detach() for s in state)
                else:  # the control: the same frames, each from the zero state
                    pred, _ = net.decide(x.reshape(-1, 1, x.shape[-1]), None, 1.0)
                    pred = pred.reshape(y.shape + pred.shape[2:])
                loss = net.loss(pred, y)
                if teacher is not None:
                    loss = (1 - cfg.distill) * loss + cfg.distill * net.loss(pred, taught)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                net.apply_weight_constraints(min_tau)
                n = y.numel()
                seen, loss_sum = seen + n, loss_sum + fit_mse(net, pred, y, loss) * n
                bar.update(n)
                bar.set_postfix(loss=f"{loss_sum / seen:.4f}")
        val = whole_segment_mse(net.eval(), val_segs, dt0, stateful)
        row = {"epoch": epoch + 1, "train_mse": loss_sum / seen, "val_mse": val,
               "train_frames_per_s": seen / (time.perf_counter() - t1), "seconds": time.perf_counter() - t1}
        rows.append(row)
        improved = val < best
        if improved:
            best = val
            save_model(out, net, overwrite=True, metrics={"val_mse": best, "epoch": epoch + 1}, **meta)
        write_metrics(paths_for(out)["metrics"], rows)
        tqdm.write(f"epoch {epoch + 1}/{cfg.epochs}: train MSE {row['train_mse']:.5f}, val MSE {val:.5f}"
                   f"{' (best, saved)' if improved else ''}", file=sys.stderr)
    bar.close()
    if rows and math.isfinite(rows[0]["val_mse"]):
        plot_losses(rows, paths_for(out)["plot"], f"{cfg.arch}, NCPs over a frozen trunk")
    return out
