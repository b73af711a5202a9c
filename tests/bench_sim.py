"""Benchmark the headless simulator's renderer (a script that prints a table; not a test).

    .venv/bin/python tests/bench_sim.py [--json OUT.json]

`--json OUT.json` also writes the printed tables there with the commit, date, machine and
command (models/results.py).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from models.results import PrintedTables
from recordings.worlds.synthetic.render import WEATHERS, render
from recordings.worlds.synthetic.track import TRACKS


def main() -> None:
    torch.set_num_threads(1)
    print("renderer, 320x160 centre camera, one core (frames/s)")
    print("| track | " + " | ".join(WEATHERS) + " |")
    print("|---|" + "---|" * len(WEATHERS))
    for t in TRACKS.values():
        row = []
        for w in WEATHERS:
            idx = np.arange(0, len(t.centre), 7)[:300]
            t0 = time.perf_counter()
            for i in idx:
                render(t, *t.centre[i], float(t.heading(i)), w, index_hint=int(i))
            row.append(f"{len(idx) / (time.perf_counter() - t0):.0f}")
        print(f"| {t.name} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    with PrintedTables.from_argv():
        main()
