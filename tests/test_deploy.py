"""What people run next to the simulator: /healthz, /metrics, the live dashboard in a real
headless Chromium, and bidil-video."""

import os
import subprocess
import time

import cv2
import numpy as np
import pytest
import requests

from recordings.screenshot import find_chromium, headless
from tests.conftest import ROOT, SAMPLE, run_cli, start_server
from tests.test_server import FRAMES, drive

ARTIFACTS = ROOT / "test-artifacts"


@pytest.fixture(scope="module")
def server(model_file):
    with start_server(str(model_file)) as s:
        yield s


def test_healthz(server):
    r = requests.get(server.http + "/healthz", timeout=5)
    assert r.status_code == 200
    h = r.json()
    assert h["status"] == "ok" and h["model"] == "v2.pt" and h["sessions"] == 0 and h["uptime_s"] > 0


def test_metrics_parse_as_prometheus_text(server):
    from prometheus_client.parser import text_string_to_metric_families

    drive(server.url, FRAMES[:5])
    text = requests.get(server.http + "/metrics", timeout=5).text
    families = {f.name: f for f in text_string_to_metric_families(text)}
    assert {"bidil_frames", "bidil_errors", "bidil_sessions", "bidil_latency_seconds"} <= set(families)
    frames = next(s.value for s in families["bidil_frames"].samples if s.name == "bidil_frames_total")
    assert frames >= 5
    hist = families["bidil_latency_seconds"]
    assert hist.type == "histogram"
    buckets = [s.value for s in hist.samples if s.name.endswith("_bucket")]
    assert buckets == sorted(buckets) and buckets[-1] == frames  # cumulative, +Inf holds all
    count = next(s.value for s in hist.samples if s.name.endswith("_count"))
    assert count == frames


def chromium() -> str:
    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("CI must install Debian's chromium (see .ci/run)")
        pytest.skip("chromium is not installed here (apt-get install chromium)")
    return exe


def test_dashboard_shows_a_replay_live(server, tmp_path):
    exe = chromium()
    page = requests.get(server.http + "/", timeout=5).text
    assert "<script src=\"/dashboard/dashboard.js\">" in page and "http" not in page.split("<body>")[1]
    replay = subprocess.Popen([str(ROOT / ".venv" / "bin" / "bidil-replay") if (ROOT / ".venv").exists()
                               else "bidil-replay", str(SAMPLE), "--url", server.url, "--realtime",
                               "--report", str(tmp_path / "replay")],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while True:  # the replay's session with frames, read now: on a busy machine the replay can end first
            state = requests.get(server.http + "/api/state", timeout=5).json()
            if state["sessions"] and state["sessions"][0]["frames"] > 0:
                break
            assert time.monotonic() < deadline, "the replay did not connect"
            time.sleep(0.1)
        time.sleep(1.0)
        dom = headless(exe, server.http + "/", tmp_path / "profile", "--dump-dom")
        assert dom.returncode == 0, dom.stderr[-2000:]
        ARTIFACTS.mkdir(exist_ok=True)
        shot = ARTIFACTS / "dashboard.png"
        r = headless(exe, server.http + "/", tmp_path / "profile", f"--screenshot={shot}")
        assert r.returncode == 0, r.stderr[-2000:]
    finally:
        replay.wait(60)
    assert replay.returncode == 0
    html = dom.stdout
    assert 'class="session"' in html and "session " in html
    assert " mph" in html and " ms" in html and "°" in html  # numbers were filled in by the page's script
    assert state["sessions"] and state["sessions"][0]["frames"] > 0
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[:2] == (720, 1280)
    assert img.std() > 10  # not a blank page: the camera frame and chart are drawn


def test_api_frame_serves_the_latest_jpeg(server):
    from recordings.sim_client import SimulatorClient

    with SimulatorClient(server.url) as c:
        c.recv_reply()
        c.send_telemetry(0.0, 0.0, 5.0, FRAMES[3])
        c.recv_reply()
        sid = requests.get(server.http + "/api/state", timeout=5).json()["sessions"][-1]["sid"]
        r = requests.get(f"{server.http}/api/frame/{sid}.jpg", timeout=5)
        assert r.status_code == 200 and r.headers["Content-Type"] == "image/jpeg" and r.content == FRAMES[3]
    assert requests.get(f"{server.http}/api/frame/nobody.jpg", timeout=5).status_code == 404


def test_video_of_a_recording(tmp_path):
    out = tmp_path / "drive.mp4"
    r = run_cli("bidil-video", str(SAMPLE), "--fps", "30", "-o", str(out))
    assert r.returncode == 0, r.stderr
    cap = cv2.VideoCapture(str(out))
    frames = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        frames.append(img)
    assert len(frames) == 150 and frames[0].shape == (160, 320, 3)
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(30.0)
    original = cv2.imread(str(sorted((SAMPLE / "IMG").glob("*.jpg"))[10]))
    assert np.abs(frames[10].astype(int) - original.astype(int)).mean() < 8  # the same picture, re-encoded
    r = run_cli("bidil-video", str(SAMPLE), "-o", str(out))
    assert r.returncode == 2 and "exists" in r.stderr
