"""Results as data: what an experiment script writes beside its table, so that a figure can be
traced to the code, the machine and the command that made it."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def commit() -> str:
    """The checkout's commit (with "+dirty" where tracked files differ from it), or "unknown"."""
    try:
        head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine() -> str:
    """The processor's name and the cores this process may use, e.g. "AMD EPYC 7B13, 2 cores"."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{name}, {cores} cores"


def stamp(argv: list[str] | None = None) -> dict:
    """The commit, the date (UTC), the machine and the exact command of this run."""
    args = sys.argv[1:] if argv is None else argv
    prog = f"python -m {sys.modules['__main__'].__spec__.name}" if getattr(sys.modules.get("__main__"), "__spec__", None) \
        else Path(sys.argv[0]).name
    return {"commit": commit(), "date": datetime.now(timezone.utc).strftime("%Y-%m-%d"), "machine": machine(),
            "command": " ".join([prog, *args])}


def write_results(path: Path, results: dict, started: dict | None = None) -> Path:
    """`results` with the run's stamp (`started`: stamp() taken when the run began, as its code
    and command were then; default: now), as JSON at `path`; an existing file is never
    overwritten (the caller picks a new name or removes it)."""
    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path} exists; remove it or choose another file")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**(started or stamp()), **results}, indent=1) + "\n")
    return path
