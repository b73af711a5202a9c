"""Benchmark the model package (a script that prints tables; not a test).

    .venv/bin/python tests/bench_models.py

1. LTC sequence forward + backward, batch 40 x 16 steps, on each cnn_dncp_v2 wiring, against
   ncps.torch.LTCCell with the same weights (outputs checked equal first). Both on one thread.
2. The full cnn_dncp_v2 single step (batch 1, no grad) on one thread: p50 and p99.

`--json OUT.json` also writes the printed tables there with the commit, date, machine and
command (models/results.py).
"""

from __future__ import annotations

import platform
import time

import numpy as np
import torch

from models.ltc import LtcCell
from models.nets import ARCHITECTURES, DriveNet
from models.results import PrintedTables
from models.wiring import ncp_wiring


def timeit(fn, repeats: int, warmup: int = 5) -> np.ndarray:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return np.array(out) * 1e3


def bench_ltc(repeats: int = 40) -> None:
    from ncps.torch import LTCCell
    from ncps.wirings import NCP

    print("LTC sequence forward+backward, batch 40 x 16 steps, 1 thread (ms)")
    print("| wiring | ncps p50 | bidil p50 | speed-up | max abs dy |")
    print("|---|---|---|---|---|")
    for params in ARCHITECTURES["cnn_dncp_v2"]["ncps"]:
        torch.manual_seed(0)
        ours = LtcCell(ncp_wiring(100, *params))
        ref = LTCCell(NCP(*params), in_features=100)
        ref.load_state_dict(ours.state_dict())
        x = torch.randn(40, 16, 100)
        dt = torch.rand(40, 16) + 0.5

        def ncps_run():
            h = torch.zeros(40, ref.state_size)
            ys = []
            for t in range(16):
                y, h = ref(x[:, t], h, dt[:, t : t + 1])
                ys.append(y)
            return torch.stack(ys, 1)

        diff = (ncps_run() - ours.sequence(x, None, dt)[0]).abs().max().item()
        t_ref = timeit(lambda: ncps_run().square().sum().backward(), repeats)
        t_ours = timeit(lambda: ours.sequence(x, None, dt)[0].square().sum().backward(), repeats)
        name = f"{params[0]}/{params[1]} ({params[0] + params[1] + params[2]} units)"
        p_ref, p_ours = np.median(t_ref), np.median(t_ours)
        print(f"| {name} | {p_ref:.2f} | {p_ours:.2f} | {p_ref / p_ours:.1f}x | {diff:.1e} |")


def bench_step(repeats: int = 2000) -> None:
    torch.manual_seed(0)
    net = DriveNet("cnn_dncp_v2").eval()
    frame = torch.rand(1, 66, 200, 3) * 255
    state = [net.initial_state(1)]

    @torch.no_grad()
    def step():
        _, state[0] = net.step(frame, state[0], 1.0)

    t = timeit(step, repeats, warmup=50)
    print("\ncnn_dncp_v2 single step (batch 1, no grad, 1 thread, state carried)")
    print("| p50 ms | p99 ms | mean ms |")
    print("|---|---|---|")
    print(f"| {np.percentile(t, 50):.3f} | {np.percentile(t, 99):.3f} | {t.mean():.3f} |")


def main() -> None:
    torch.set_num_threads(1)
    print(f"machine: {platform.processor() or platform.machine()}, {torch.get_num_threads()} thread, torch {torch.__version__}\n")
    bench_ltc()
    bench_step()


if __name__ == "__main__":
    with PrintedTables.from_argv():
        main()
