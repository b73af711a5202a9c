"""Deciding between two drivers with confidence: the paired difference in road departures per
100 s, with a 95% bootstrap interval over the units they were both scored on (seeds, folds,
recordings), and the word it licenses.

A unit is one drive of each driver on the same frames: (departures, elapsed s) for A and for B.
The difference is pooled as NVIDIA pools autonomy (departures summed over elapsed time summed),
A minus B, per 100 s: negative means A leaves the road less often. The interval resamples the
units with replacement (``N_BOOT`` times, seeded) and takes the percentiles. The verdict is
``better`` when the whole interval is below 0, ``worse`` when it is above, ``tie`` otherwise;
one unit gets no verdict. With few units the interval is wide, and says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

N_BOOT = 10_000
LEVEL = 0.95
MIN_UNITS = 2      # one unit has no spread to resample: no verdict

Unit = tuple[float, float]  # (departures, elapsed s)


@dataclass(frozen=True)
class Comparison:
    """A minus B in departures per 100 s, its bootstrap interval, the verdict, the unit count."""

    difference: float
    low: float
    high: float
    verdict: str
    units: int

    def __str__(self) -> str:
        return (f"{self.difference:+.2f} departures per 100 s [{self.low:+.2f}, {self.high:+.2f}] "
                f"({LEVEL:.0%} interval over {self.units} units): {self.verdict}")

    def brief(self) -> str:
        """The table cell's form: "+0.62 [+0.44, +0.99] worse"."""
        return f"{self.difference:+.2f} [{self.low:+.2f}, {self.high:+.2f}] {self.verdict}"


def rate_per_100s(units: np.ndarray) -> np.ndarray:
    """Pooled departures per 100 s of unit arrays shaped (..., n, 2)."""
    return 100.0 * units[..., 0].sum(axis=-1) / units[..., 1].sum(axis=-1)


def paired_difference(a: Sequence[Unit], b: Sequence[Unit], n_boot: int = N_BOOT, seed: int = 0,
                      level: float = LEVEL) -> Comparison:
    """A against B over paired units (a[i] and b[i]: the same seed, fold or recording)."""
    ua, ub = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
    if len(ua) != len(ub) or not len(ua):
        raise ValueError(f"paired units needed: {len(ua)} against {len(ub)}")
    if (ua[:, 1] <= 0).any() or (ub[:, 1] <= 0).any() or (ua[:, 0] < 0).any() or (ub[:, 0] < 0).any():
        raise ValueError("each unit needs departures >= 0 and elapsed s > 0")
    diff = float(rate_per_100s(ua) - rate_per_100s(ub))
    pick = np.random.default_rng(seed).integers(0, len(ua), size=(n_boot, len(ua)))
    boot = rate_per_100s(ua[pick]) - rate_per_100s(ub[pick])
    low, high = (float(np.percentile(boot, q)) for q in (50 * (1 - level), 50 * (1 + level)))
    verdict = ("too few units" if len(ua) < MIN_UNITS else "better" if high < 0 else "worse" if low > 0 else "tie")
    return Comparison(round(diff, 3), round(low, 3), round(high, 3), verdict, len(ua))


def runs_units(runs: list[dict]) -> list[Unit]:
    """Units from recorded-world summaries (RecordedWorld.summary), one per drive."""
    return [(float(r["interventions"]), float(r["elapsed_s"])) for r in runs]


def autonomy_drives(data: dict, model: str, speed: str = "server") -> dict[str, dict]:
    """`model`'s drives at `speed` in an autonomy-table result (autonomy --json), as recorded-world
    summaries by recording (its resolved path)."""
    return {str(Path(r["log"]).resolve()): r for r in data["models"][model][speed]["runs"]}


def paired_by_log(a: dict[str, dict], b: dict[str, dict]) -> Comparison:
    """A against B over the recordings both drove (recording -> recorded-world summary)."""
    logs = [g for g in a if g in b]
    return paired_difference(runs_units([a[g] for g in logs]), runs_units([b[g] for g in logs]))


def report_drives(report: dict, track: str | None = None) -> dict[str, dict]:
    """The drives of a bidil-train --recipe closing report (of `track`'s recordings, or all), as
    recorded-world summaries with the keys runs_units reads, by recording (its resolved path);
    the pooled rows left out."""
    return {str(Path(r["recording"]).resolve()): {"interventions": r["departures"], "elapsed_s": r["seconds"]}
            for r in report["rows"] if not r["recording"].endswith("(pooled)") and (track is None or r["track"] == track)}


def main(argv: list[str] | None = None) -> None:
    """python -m recordings.experiments.compare A B RESULTS.json... [--speed server]: A against B,
    paired log by log, over the drives of the autonomy table's JSON files (autonomy --json; a
    row may come from one file and its partner from another) and of bidil-train --recipe's closing
    reports (each a driver named by its file: mine.report.json is "mine"). NAME@FILE takes NAME's
    drives from that file alone (its name or stem), for two files with a driver of the same name."""
    import argparse
    import json

    p = argparse.ArgumentParser(prog="python -m recordings.experiments.compare", description=main.__doc__)
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("results", nargs="+", type=Path)
    p.add_argument("--speed", choices=("server", "recorded"), default="server")
    args = p.parse_args(argv)
    if args.a == args.b:
        p.error("A and B are the same driver (NAME@FILE names one file's)")
    drives: dict[str, dict[str, dict]] = {args.a: {}, args.b: {}}  # name -> log -> summary

    def wanted(name: str, path: Path) -> list[str]:
        return [d for d in drives if d == name or d in (f"{name}@{path.name}", f"{name}@{path.stem}")]

    for path in args.results:
        data = json.loads(path.read_text())
        if "models" not in data and "rows" in data:  # a closing report of bidil-train --recipe, named by its file
            name = path.name.removesuffix(".json").removesuffix(".report")
            for d in wanted(name, path) if args.speed == "server" else []:
                drives[d].update(report_drives(data))
            continue
        for name, modes in data["models"].items():
            for d in wanted(name, path) if args.speed in modes else []:
                drives[d].update(autonomy_drives(data, name, args.speed))
    if not any(log in drives[args.b] for log in drives[args.a]):
        p.error(f"no log with {args.speed}-speed drives of both {args.a} and {args.b} in {', '.join(map(str, args.results))}")
    c = paired_by_log(drives[args.a], drives[args.b])
    print(f"{args.a} against {args.b} ({args.speed} speed, {c.units} logs): {c}")


if __name__ == "__main__":
    main()
