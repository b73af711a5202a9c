"""Benchmark training (a script that prints tables; not a test).

    .venv/bin/python tests/bench_train.py [--steps 10]

cnn_dncp_v2 in sequence mode, batch 40 windows x 16 frames, forward + backward + Adam step on
the same uint8 batch, with identical weights and outputs. All loops use all the machine's
threads, as bidil-train does, and take turns step by step. Rows:
- the ncps-based equivalent loop: PilotNet in PyTorch's default (NCHW) layout and the two NCPs as
  ``ncps.torch.LTCCell`` stepped frame by frame. (``ncps.torch.LTC`` itself cannot be used: it
  squeezes the timespans to (B,), which does not broadcast against (B, units) for B > 1.)
- the same loop given a copy of bidil's encoder (channels-last trunk), so that only the LTC differs;
- bidil's DriveNet at float32, and with ``--precision bf16`` (trunk in bfloat16, LTC in float32).
A second table times bidil-train's data loader on ../shared/data/udacity (skipped when absent):
reading, augmenting (p 0.6) and preprocessing one batch, which the step above does not include.

`--json OUT.json` also writes the printed tables there with the commit, date, machine and
command (models/results.py).
"""

from __future__ import annotations

import argparse
import copy
import platform
import time
from pathlib import Path

import numpy as np
import torch

from models.ltc import run_cells
from models.nets import ARCHITECTURES, DriveNet
from models.results import PrintedTables

SHARED_LOGS = Path(__file__).resolve().parents[2] / "shared" / "data" / "udacity"


class NcpsDriveNet(torch.nn.Module):
    """cnn_dncp_v2 with ncps' LTCCell in place of bidil's solver, same weights.

    shared_encoder=False: the trunk as one would write it, in PyTorch's default NCHW layout.
    shared_encoder=True: a copy of bidil's own encoder (channels-last), so only the LTC differs.
    """

    def __init__(self, ours: DriveNet, shared_encoder: bool) -> None:
        super().__init__()
        from ncps.torch import LTCCell
        from ncps.wirings import NCP

        self.shared_encoder = shared_encoder
        self.net = copy.deepcopy(ours)
        del self.net.ncps
        if not shared_encoder:
            self.net.trunk.to(memory_format=torch.contiguous_format)
        self.cells = torch.nn.ModuleList()
        for params, cell in zip(ARCHITECTURES[ours.arch]["ncps"], ours.ncps):
            ref = LTCCell(NCP(*params), in_features=100)
            ref.load_state_dict(cell.state_dict())
            self.cells.append(ref)

    def forward(self, frames, dt):
        b, t = frames.shape[:2]
        frames = frames.reshape(b * t, *frames.shape[2:])
        if self.shared_encoder:
            f = self.net.encode(frames)
        else:
            x = frames.permute(0, 3, 1, 2).contiguous().float() / 127.5 - 1.0
            f = torch.relu(self.net.features(self.net.trunk(x).flatten(1)))
        return self.ltc(f.reshape(b, t, -1), dt)

    def ltc(self, f, dt):
        """Features (B, T, 100) -> steering (B, T): the NCPs stepped frame by frame, as with ncps."""
        b, t = f.shape[:2]
        outs = []
        for cell in self.cells:
            h = torch.zeros(b, cell.state_size)
            ys = []
            for k in range(t):
                y, h = cell(f[:, k], h, dt[:, k : k + 1])
                ys.append(y[:, 0])
            outs.append(torch.stack(ys, 1))
        return torch.stack(outs).mean(0)


def time_interleaved(loops: dict, x, y, dt, steps: int) -> dict[str, float]:
    """Median s/step of each (model, forward, bf16) loop. The loops take turns step by step, so a
    slow spell of a shared machine hits them all alike."""
    opts = {name: torch.optim.Adam(m.parameters(), lr=1e-4) for name, (m, _, _) in loops.items()}
    times: dict[str, list[float]] = {name: [] for name in loops}
    for i in range(steps + 2):
        for name, (model, forward, bf16) in loops.items():
            t = time.perf_counter()
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                out = forward(x, dt)
            loss = torch.nn.functional.mse_loss(out.float(), y)
            opts[name].zero_grad()
            loss.backward()
            opts[name].step()
            if i >= 2:  # warm-up
                times[name].append(time.perf_counter() - t)
    return {name: float(np.median(v)) for name, v in times.items()}


def time_ltc(ours: DriveNet, ref: NcpsDriveNet, dt, repeats: int) -> tuple[float, float]:
    """Median s of forward + backward of the two NCPs alone on (40, 16, 100) features: (ncps, bidil)."""
    f = torch.rand(*dt.shape, 100, requires_grad=True)
    def bidil():  # what DriveNet.forward does after the encoder
        ys, _ = run_cells(list(ours.ncps), f, [None] * len(ours.ncps), dt)
        return torch.stack([y[..., 0] for y in ys]).mean(0)

    runs = {"ncps": lambda: ref.ltc(f, dt), "bidil": bidil}
    times: dict[str, list[float]] = {k: [] for k in runs}
    for i in range(repeats + 2):
        for name, run in runs.items():
            t = time.perf_counter()
            run().sum().backward()
            if i >= 2:
                times[name].append(time.perf_counter() - t)
    return float(np.median(times["ncps"])), float(np.median(times["bidil"]))


def loader_dataset(seq_len: int = 16, recovery: bool = False):
    """bidil-train's training dataset on the shared lake logs, or None where they are absent:
    windows of `seq_len` frames, augment p 0.6 (recovery: view-synthesis samples, frame mode)."""
    logs = [SHARED_LOGS / "lake_curves", SHARED_LOGS / "lake_recover"]
    if not all(p.is_dir() for p in logs):
        return None
    from models.dataset import WindowDataset, load_recordings, nominal_dt_s, split

    recs = load_recordings(logs, ("center", "left", "right"))
    train, _ = split(recs, 0.2)
    return WindowDataset(train, seq_len, 1, "second" if seq_len > 1 else "frame", nominal_dt_s(recs), 0.6, 0,
                         recovery)


def time_loaders(datasets: list, batches: int) -> list[float]:
    """Median seconds per batch of 40 items of bidil-train's loader for each dataset, the
    datasets taking turns batch by batch (so that a change in the machine's load hits all)."""
    from models.train import batches as loader

    iters = [iter(loader(ds, 40, np.random.default_rng(0).permutation(len(ds)), 0)) for ds in datasets]
    times: list[list[float]] = [[] for _ in datasets]
    for _ in range(batches):
        for it, got in zip(iters, times):
            t = time.perf_counter()
            next(it)
            got.append(time.perf_counter() - t)
    return [float(np.median(t)) for t in times]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--loader-only", action="store_true",
                   help="only the data-loader table (to compare loaders: PYTHONPATH=OTHER_CHECKOUT ...)")
    a = p.parse_args()
    if a.loader_only:
        return print_loader(None)
    torch.manual_seed(0)
    ours = DriveNet("cnn_dncp_v2").train()
    ours_bf16 = copy.deepcopy(ours)
    refs = {shared: NcpsDriveNet(ours, shared_encoder=shared) for shared in (False, True)}
    x = (torch.rand(40, 16, 66, 200, 3) * 255).to(torch.uint8)
    y = torch.rand(40, 16) - 0.5
    dt = torch.rand(40, 16) * 0.05 + 0.06
    with torch.no_grad():  # eval mode: no dropout, so the outputs must agree
        mine = ours.eval()(x[:4], None, dt[:4])[0]
        diff = max((mine - r.eval()(x[:4], dt[:4])).abs().max().item() for r in refs.values())
    for m in (ours, ours_bf16, *refs.values()):
        m.train()

    loops = {"ncps loop: PyTorch-default NCHW trunk + ncps LTCCell per frame": (refs[False], refs[False], False),
             "ncps loop given bidil's channels-last encoder (only the LTC differs)": (refs[True], refs[True], False),
             "bidil DriveNet, float32": (ours, lambda x_, dt_: ours(x_, None, dt_)[0], False),
             "bidil DriveNet, --precision bf16 (CNN trunk in bfloat16)":
                 (ours_bf16, lambda x_, dt_: ours_bf16(x_, None, dt_)[0], True)}
    rows = list(time_interleaved(loops, x, y, dt, a.steps).items())
    frames = x.shape[0] * x.shape[1]
    base, shared, fp32 = rows[0][1], rows[1][1], rows[2][1]
    print(f"machine: {platform.machine()}, {torch.get_num_threads()} threads, torch {torch.__version__}\n")
    print("cnn_dncp_v2 sequence-mode training step, batch 40 x 16 frames (forward + backward + Adam)")
    print("| loop | s/step | frames/s | vs the ncps loop |")
    print("|---|---|---|---|")
    for name, t in rows:
        print(f"| {name} | {t:.3f} | {frames / t:.0f} | {base / t:.2f}x |")
    print(f"\nbidil at float32: {base / fp32:.2f}x the ncps loop, {shared / fp32:.2f}x the ncps loop that shares "
          f"its encoder. Max |output difference| at float32: {diff:.1e}. Medians of {a.steps} steps, the loops "
          f"taking turns.")
    ltc_ncps, ltc_ours = time_ltc(ours, refs[True], dt, a.steps)
    print(f"\nThe two NCPs alone, forward + backward on the 100 features: ncps {ltc_ncps * 1e3:.1f} ms, bidil "
          f"{ltc_ours * 1e3:.1f} ms ({ltc_ncps / ltc_ours:.1f}x), so the rest of bidil's float32 step (CNN trunk, "
          f"loss, Adam) is {1 - ltc_ours / fp32:.0%} of it. Bound for the loop sharing the encoder, with an LTC "
          f"that cost nothing: {shared / (shared - ltc_ncps):.2f}x.")
    print_loader(fp32)


def print_loader(step_s: float | None) -> None:
    """The data-loader table; `step_s`, bidil's float32 step, adds the in-series row."""
    windows = loader_dataset()
    if windows is None:
        print(f"\n(no {SHARED_LOGS}: data-loader table skipped)")
        return
    t_load, = time_loaders([windows], 8)
    frames = 40 * 16
    print(f"\nbidil-train's data loader on the shared lake logs ({len(windows)} training windows, augment p 0.6)")
    print("| | s/batch | frames/s |")
    print("|---|---|---|")
    print(f"| loading one 40 x 16 batch | {t_load:.3f} | {frames / t_load:.0f} |")
    if step_s is not None:
        print(f"| loading + float32 step, in series (bidil-train, --workers 0) | {t_load + step_s:.3f} | "
              f"{frames / (t_load + step_s):.0f} |")
    plain, views = time_loaders([loader_dataset(1), loader_dataset(1, recovery=True)], 20)
    print("\nframe mode, batches of 40 frames, augment p 0.6: the side cameras and pixel shift against "
          "view-synthesis recovery (bidil-train --recovery), taking turns batch by batch, medians of 20")
    print("| augmentation | s/batch | frames/s | vs side cameras + shift |")
    print("|---|---|---|---|")
    print(f"| side cameras +-0.2, shift 0.002/px | {plain:.4f} | {40 / plain:.0f} | 1.00x |")
    print(f"| recovery views (+-1.5 m, +-10 deg, return-to-path labels) | {views:.4f} | {40 / views:.0f} | "
          f"{plain / views:.2f}x |")


if __name__ == "__main__":
    with PrintedTables.from_argv():
        main()
