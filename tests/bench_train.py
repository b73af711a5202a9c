"""Benchmark training (a script that prints a table; not a test).

    .venv/bin/python tests/bench_train.py [--steps 8]

cnn_dncp_v2 in sequence mode, batch 40 windows x 16 frames, forward + backward + Adam step on
the same preprocessed inputs: bidil's DriveNet against the same network whose two NCPs are
ncps.torch.LTCCell stepped frame by frame (the usual ncps loop), with identical weights and
outputs. Both use all the machine's threads, as bidil-train does. A third row runs bidil with
`--precision bf16` (the CNN trunk under bfloat16 autocast; the LTC stays float32).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from models.nets import ARCHITECTURES, DriveNet


class NcpsDriveNet(torch.nn.Module):
    """cnn_dncp_v2 with ncps' LTCCell in place of bidil's solver (same trunk, same weights)."""

    def __init__(self, ours: DriveNet) -> None:
        super().__init__()
        from ncps.torch import LTCCell
        from ncps.wirings import NCP

        self.trunk, self.features = ours.trunk, ours.features
        self.cells = torch.nn.ModuleList()
        for params, cell in zip(ARCHITECTURES[ours.arch]["ncps"], ours.ncps):
            ref = LTCCell(NCP(*params), in_features=100)
            ref.load_state_dict(cell.state_dict())
            self.cells.append(ref)

    def forward(self, frames, dt):
        b, t = frames.shape[:2]
        x = frames.reshape(b * t, *frames.shape[2:]).permute(0, 3, 1, 2) / 127.5 - 1.0
        f = torch.relu(self.features(self.trunk(x).flatten(1))).reshape(b, t, -1)
        outs = []
        for cell in self.cells:
            h = torch.zeros(b, cell.state_size)
            ys = []
            for k in range(t):
                y, h = cell(f[:, k], h, dt[:, k : k + 1])
                ys.append(y[:, 0])
            outs.append(torch.stack(ys, 1))
        return torch.stack(outs).mean(0)


def time_steps(model, forward, x, y, dt, steps: int, bf16: bool = False) -> float:
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    times = []
    for i in range(steps + 2):
        t = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out = forward(x, dt)
        loss = torch.nn.functional.mse_loss(out.float(), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i >= 2:
            times.append(time.perf_counter() - t)
    return float(np.median(times))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=8)
    a = p.parse_args()
    torch.manual_seed(0)
    ours = DriveNet("cnn_dncp_v2").train()
    ref = NcpsDriveNet(DriveNet("cnn_dncp_v2")).train()
    ref.load_state_dict({**{k: v for k, v in ours.state_dict().items() if not k.startswith("ncps")},
                         **{f"cells.{k[5:]}": v for k, v in ours.state_dict().items() if k.startswith("ncps")}},
                        strict=False)
    for c_ref, c_ours in zip(ref.cells, ours.ncps):
        c_ref.load_state_dict(c_ours.state_dict())
    x = torch.rand(40, 16, 66, 200, 3) * 255
    y = torch.rand(40, 16) - 0.5
    dt = torch.rand(40, 16) * 0.05 + 0.06
    ours.eval(), ref.eval()  # same dropout mask (none) for the output check
    with torch.no_grad():
        diff = (ours(x[:4], None, dt[:4])[0] - ref(x[:4], dt[:4])).abs().max().item()
    ours.train(), ref.train()
    t_ref = time_steps(ref, ref, x, y, dt, a.steps)
    t_ours = time_steps(ours, lambda x_, dt_: ours(x_, None, dt_)[0], x, y, dt, a.steps)
    t_bf16 = time_steps(ours, lambda x_, dt_: ours(x_, None, dt_)[0], x, y, dt, a.steps, bf16=True)
    frames = x.shape[0] * x.shape[1]
    print(f"machine: {platform.machine()}, {torch.get_num_threads()} threads, torch {torch.__version__}\n")
    print("cnn_dncp_v2 sequence-mode training step, batch 40 x 16 frames (forward + backward + Adam)")
    print("| loop | s/step | frames/s |")
    print("|---|---|---|")
    print(f"| ncps LTCCell per frame | {t_ref:.3f} | {frames / t_ref:.0f} |")
    print(f"| bidil DriveNet, float32 | {t_ours:.3f} | {frames / t_ours:.0f} |")
    print(f"| bidil DriveNet, --precision bf16 (CNN trunk in bfloat16) | {t_bf16:.3f} | {frames / t_bf16:.0f} |")
    print(f"\nspeed-up over the ncps loop: {t_ref / t_ours:.2f}x at float32, {t_ref / t_bf16:.2f}x with bf16; "
          f"max |output difference| at float32 {diff:.1e}")


if __name__ == "__main__":
    main()
