"""What CI costs: `.ci/run` on a fresh clone, phase by phase (a script that prints a table; not a test).

    .venv/bin/python tests/bench_ci.py [--rev HEAD] [--shared]

Clones the repository at REV into a new temporary folder (`git clone`, then a checkout of REV), runs
`bash .ci/run` there as CI does (its own fresh .venv, the tests, the image, bidil-sim's lap, the
closed-loop replay, the soak) and prints, from the `--- N s since the start: PHASE` lines that
.ci/run writes, the seconds of each phase and since the start, with pytest's own summary line.
Without --shared the clone sits where no ../shared is beside it, as on CI (the tests that read it
skip); with --shared, ../shared is linked beside it. The clone is removed afterwards; a failing
run prints the end of its output and exits 1.

`--json OUT.json` also writes the printed table there with the commit, date, machine and command
(models/results.py).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from models.results import PrintedTables

REPO = Path(__file__).resolve().parents[1]
PHASE = re.compile(r"^--- (\d+) s since the start: (.+)$")
PYTEST = re.compile(r"^=+ (.*(passed|failed).*) =+$")


def phases(output: str) -> list[tuple[str, int]]:
    """(phase, seconds since the start) for each `--- N s since the start: PHASE` line."""
    return [(m.group(2), int(m.group(1))) for m in map(PHASE.match, output.splitlines()) if m]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rev", default="HEAD", help="the commit to clone (default HEAD)")
    p.add_argument("--shared", action="store_true", help="link ../shared beside the clone")
    a = p.parse_args()
    rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short=12", a.rev], capture_output=True, text=True,
                         check=True).stdout.strip()
    root = Path(tempfile.mkdtemp(prefix="bench-ci-"))
    clone = root / "repo"
    try:
        subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
        subprocess.run(["git", "-C", str(clone), "checkout", "-q", rev], check=True)
        if a.shared:
            (root / "shared").symlink_to(REPO.parent / "shared")
        t = time.perf_counter()
        r = subprocess.run(["bash", ".ci/run"], cwd=clone, capture_output=True, text=True)
        wall = time.perf_counter() - t
    finally:
        shutil.rmtree(root, ignore_errors=True)
    if r.returncode != 0:
        print((r.stdout + r.stderr)[-4000:], file=sys.stderr)
        raise SystemExit(f".ci/run failed with {r.returncode} after {wall:.0f} s")
    summary = next((m.group(1) for m in map(PYTEST.match, r.stdout.splitlines()) if m), "?")
    print(f".ci/run on a fresh clone of {rev}, ../shared {'linked beside it' if a.shared else 'absent'}; "
          f"pytest: {summary}")
    print("| phase | s | s since the start |")
    print("|---|---|---|")
    last = 0
    for name, at in phases(r.stdout):
        print(f"| {name} | {at - last} | {at} |")
        last = at
    print(f"| all (the command's wall clock) | | {wall:.0f} |")


if __name__ == "__main__":
    with PrintedTables.from_argv():
        main()
