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

REPO = Path(__file__).resolve().parents[1]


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
    script = Path(sys.argv[0]).resolve()
    if getattr(sys.modules.get("__main__"), "__spec__", None):
        prog = f"python -m {sys.modules['__main__'].__spec__.name}"
    elif script.suffix == ".py" and script.is_relative_to(REPO):
        prog = f"python {script.relative_to(REPO)}"  # a script of the repository's, e.g. tests/bench_sim.py
    else:
        prog = script.name  # a console script, e.g. bidil-train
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


def markdown(head: list[str], rows: list[list[str]]) -> str:
    """A Markdown table, as every script prints one and the docs' tables are generated."""
    return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                     + ["| " + " | ".join(map(str, r)) + " |" for r in rows]) + "\n"


def markdown_tables(text: str) -> list[dict]:
    """The Markdown tables in printed `text`, each with the line printed before it as its title:
    [{"title", "head", "rows"}], cells as printed."""
    out, lines = [], text.splitlines()
    k = 0
    while k < len(lines):
        if lines[k].startswith("|") and k + 1 < len(lines) and lines[k + 1].startswith("|---"):
            title = next((x for x in reversed(lines[:k]) if x.strip() and not x.startswith("|")), "")
            split = lambda row: [c.strip() for c in row.strip().strip("|").split("|")]  # noqa: E731
            head, k = split(lines[k]), k + 2
            rows = []
            while k < len(lines) and lines[k].startswith("|"):
                rows.append(split(lines[k]))
                k += 1
            out.append({"title": title.strip(), "head": head, "rows": rows})
        else:
            k += 1
    return out


class PrintedTables:
    """`with PrintedTables(path):` around a script that prints Markdown tables (the benches):
    what it prints still goes to the terminal, and at the end its tables are written to `path` as
    JSON with the run's stamp (write_results: never overwritten). path None: nothing is written."""

    def __init__(self, path: Path | None, argv: list[str] | None = None) -> None:
        self.path, self.started, self.printed = path, stamp(argv), []
        if path is not None and Path(path).exists():
            raise FileExistsError(f"{path} exists; remove it or choose another file")

    def __enter__(self) -> "PrintedTables":
        self.stdout = sys.stdout
        outer = self

        class Tee:
            def write(self, s: str) -> int:
                outer.printed.append(s)
                return outer.stdout.write(s)

            def flush(self) -> None:
                outer.stdout.flush()

        sys.stdout = Tee()
        return self

    def __exit__(self, kind, *_) -> None:
        sys.stdout = self.stdout
        if self.path is not None and kind is None:
            write_results(self.path, {"tables": markdown_tables("".join(self.printed))}, self.started)

    @classmethod
    def from_argv(cls) -> "PrintedTables":
        """For a script's ``__main__``: takes ``--json OUT`` out of sys.argv (the script's own
        arguments stay for its parser) and writes the tables there; the stamp's command keeps it."""
        argv = sys.argv[1:]
        path = None
        if "--json" in argv:
            k = argv.index("--json")
            if k + 1 >= len(argv):
                raise SystemExit("--json needs a file")
            path = Path(argv[k + 1])
            sys.argv[1:] = argv[:k] + argv[k + 2:]
        out = cls(path, argv)
        return out
