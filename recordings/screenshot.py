"""A screenshot of the dashboard while a drive runs, taken by headless Chromium.

    python -m recordings.screenshot docs/img/dashboard.png [--model MODEL.pt]

Starts bidil-drive (the shipped default model unless --model), replays the project's sample
recording through it at its recorded pace, and shoots the dashboard page at 1280x720 once the
session has frames. Needs Debian's chromium (apt-get install chromium).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1280,720", "--virtual-time-budget=2500"]


def find_chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def headless(exe: str, url: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    """Run headless Chromium on `url` with a fresh profile folder (--dump-dom, --screenshot=...)."""
    return subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}", *args, url],
                          capture_output=True, text=True, timeout=90)


def shoot(out: Path, model: Path | None = None) -> Path:
    import requests

    from recordings.replay import drive_server
    from recordings.sample import ensure_sample

    exe = find_chromium()
    if exe is None:
        raise SystemExit("error: chromium is not installed (apt-get install chromium)")
    sample = ensure_sample(ROOT / "recordings" / "sample")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp, drive_server([str(model)] if model else []) as server:
        http = f"http://127.0.0.1:{server.port}"
        replay = subprocess.Popen([str(Path(sys.executable).parent / "bidil-replay"), str(sample), "--url", server.url,
                                   "--realtime", "--report", f"{tmp}/replay"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 30
            while not requests.get(http + "/api/state", timeout=5).json()["sessions"]:
                if time.monotonic() > deadline:
                    raise SystemExit("error: the replay did not connect")
                time.sleep(0.1)
            time.sleep(1.5)
            r = headless(exe, http + "/", Path(tmp) / "profile", f"--screenshot={out.resolve()}")
            if r.returncode != 0:
                raise SystemExit(f"error: chromium failed: {r.stderr.strip().splitlines()[-1:]}")
        finally:
            replay.wait(60)
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m recordings.screenshot", description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path, help="the PNG to write")
    p.add_argument("--model", type=Path)
    a = p.parse_args(argv)
    print(shoot(a.out, a.model))


if __name__ == "__main__":
    main()
