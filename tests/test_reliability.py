"""Reliability under faults and bad input: a 10,000-message fuzz over real websockets, 200
connect/disconnect cycles with abrupt closes, SIGKILL during --record, unsafe model files for
every command, and the network exposure rules. (The 20,000-frame soak is tests/soak.py, which
.ci/run calls; it prints its figures.)"""

import base64
import os
import random
import signal
import threading
import time

import cv2
import pytest
import requests

from recordings.logs.driving_log import read_driving_log
from recordings.sim_client import ProtocolError, SimulatorClient
from server import protocol
from tests.conftest import SAMPLE, run_cli, run_main, start_server, synthetic_jpeg
from tests.test_checkpoint import bad_files
from tests.test_server import FRAMES, check_steer, drive

FUZZ_MESSAGES = 10_000
CYCLES = 200
RSS_BOUND_MB = 30  # growth allowed over 200 connect/disconnect cycles


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def huge_header_jpeg() -> bytes:
    data = bytearray(FRAMES[0])
    i = data.index(b"\xff\xc0")
    data[i + 5:i + 9] = (65000).to_bytes(2, "big") * 2
    return bytes(data[:300]) + b"\xff\xd9"


def fuzz_message(rng: random.Random) -> bytes:
    """One malformed telemetry message, as the raw bytes of a text frame."""
    good = {"steering_angle": "0.0000", "throttle": "0.0000", "speed": "5.0000", "sim_time": "0.000000",
            "image": base64.b64encode(FRAMES[rng.randrange(len(FRAMES))]).decode()}
    kind = rng.randrange(9)
    t = dict(good)
    if kind == 0:  # wrong types
        key = rng.choice(list(t))
        t[key] = rng.choice([None, 1e308, -1, [], {}, True, [1, 2], {"a": 1}, "", "1e999", "nan"])
    elif kind == 1:  # missing fields
        for key in rng.sample(list(t), rng.randint(1, 4)):
            del t[key]
    elif kind == 2:  # bad base64
        t["image"] = rng.choice(["!!!", "abc", t["image"][:-3], "=" * 8, t["image"][5:] + "*"])
    elif kind == 3:  # truncated JPEG
        jpeg = FRAMES[rng.randrange(len(FRAMES))]
        t["image"] = base64.b64encode(jpeg[: rng.randrange(10, len(jpeg) - 10)]).decode()
    elif kind == 4:  # a tiny file that declares a huge image
        t["image"] = base64.b64encode(huge_header_jpeg()).decode()
    elif kind == 5:  # wrong size, or an oversized payload (rarely: each is 2 MB on the wire)
        t["image"] = ("A" * (protocol.MAX_IMAGE_CHARS + 8) if rng.random() < 0.002
                      else base64.b64encode(synthetic_jpeg(1, size=(64, 32))).decode())
    elif kind == 6:  # invalid UTF-8 inside the payload
        raw = protocol.encode_event("telemetry", t).encode()
        cut = rng.randrange(30, len(raw) - 10)
        return raw[:cut] + bytes([rng.choice([0xFF, 0xC3, 0xED, 0x80])]) + raw[cut:]
    elif kind == 7:  # deeply nested JSON
        depth = rng.randint(500, 20000)
        return ('42["telemetry",' + "[" * depth + "]" * depth + "]").encode()
    else:  # payload of the wrong type altogether
        return protocol.encode_event("telemetry", rng.choice([1, "x", [t], [[[]]], 3.5, False])).encode()
    return protocol.encode_event("telemetry", t).encode()


@pytest.mark.slow
def test_fuzz_10000_malformed_messages(sim_clock_server):  # its healthy session is compared with its lone run
    server = sim_clock_server
    alone = drive(server.url, FRAMES[:8], sim_clock=True)
    healthy_runs, stop = [], threading.Event()

    def healthy():  # a well-formed session beside the fuzz, once a second (not flat out: each costs inference)
        while not stop.is_set():
            healthy_runs.append(drive(server.url, FRAMES[:8], sim_clock=True))
            stop.wait(1.0)

    rng = random.Random(1234)
    mark = len(server.lines)
    t = threading.Thread(target=healthy)
    with SimulatorClient(server.url, timeout_s=20) as c:
        c.recv_reply()
        t.start()
        try:
            for i in range(FUZZ_MESSAGES):
                c.send_bytes_as_text(fuzz_message(rng))
                kind, payload = c.recv_reply()  # exactly one answer to each, in order
                assert kind in ("steer", "manual"), i
                if kind == "steer":
                    check_steer(kind, payload)
            c.ws.settimeout(0.5)
            with pytest.raises(ProtocolError):  # and no second answer to any of them
                c.recv_reply()
        finally:
            stop.set()
            t.join(60)
    assert server.proc.poll() is None
    assert len(healthy_runs) >= 3 and all(run == alone for run in healthy_runs)
    # one line for each safe control (waited for: a reply goes out before its log line is read)
    server.wait_for_lines("bad telemetry", int(FUZZ_MESSAGES * 0.8), since=mark)
    assert requests.get(server.http + "/healthz", timeout=5).json()["status"] == "ok"


def test_200_connect_disconnect_cycles(sim_clock_server):
    server = sim_clock_server
    before = rss_mb(server.proc.pid)
    rng = random.Random(7)
    for i in range(CYCLES):
        c = SimulatorClient(server.url).connect()
        c.recv_reply()
        how = rng.randrange(3)
        if how == 0:  # a clean close
            c.close()
        elif how == 1:  # abrupt: half a telemetry message, then the TCP socket just goes away
            msg = protocol.telemetry_message(0, 0, 1, base64.b64encode(FRAMES[0]).decode()).encode()
            from websocket import ABNF

            c.ws.send_frame(ABNF(fin=0, opcode=ABNF.OPCODE_TEXT, data=msg[:1016]))
            c.ws.sock.shutdown(2)
            c.ws.sock.close()
        else:  # a drive of a few frames, then an abrupt close
            c.send_telemetry(0, 0, 5, FRAMES[i % len(FRAMES)], sim_time_s=0.0)
            c.recv_reply()
            c.ws.sock.close()
    deadline = time.monotonic() + 15
    while requests.get(server.http + "/healthz", timeout=5).json()["sessions"] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert requests.get(server.http + "/healthz", timeout=5).json()["sessions"] == 0
    growth = rss_mb(server.proc.pid) - before
    print(f"\nRSS growth over {CYCLES} cycles: {growth:.1f} MB (bound {RSS_BOUND_MB} MB)")
    assert growth < RSS_BOUND_MB
    assert all(r != (0.0, 0.0) for r in drive(server.url, FRAMES[:3], sim_clock=True))  # and it still drives


def test_sigkill_during_record_leaves_whole_rows(tmp_path, model_file):
    rec = tmp_path / "drive"
    with start_server(str(model_file), "--record", str(rec)) as s:
        sent = []

        def loop():
            try:
                with SimulatorClient(s.url, timeout_s=5) as c:
                    c.recv_reply()
                    for i in range(100000):
                        c.send_telemetry(0, 0, 5, FRAMES[i % len(FRAMES)])
                        c.recv_reply()
                        sent.append(i)
            except ProtocolError:
                pass  # the server died under us: expected

        t = threading.Thread(target=loop)
        t.start()
        deadline = time.monotonic() + 30
        while len(sent) < 150 and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(s.proc.pid, signal.SIGKILL)
        t.join(30)
    assert len(sent) >= 150
    text = (rec / "driving_log.csv").read_text()
    assert text.endswith("\n")  # no partial last row
    rows = text.splitlines()
    assert len(rows) >= len(sent) - 1 and all(len(r.split(",")) == 7 for r in rows)
    log = read_driving_log(rec)
    assert len(log) == len(rows) and not log.missing  # every image a row names exists
    for f in log.frames:
        img = cv2.imread(str(f.center))
        assert img is not None and img.shape == (160, 320, 3)


@pytest.mark.slow
def test_unsafe_model_files_are_refused_by_every_command(tmp_path, model_file, capsys):
    """Every command that loads a model, each bad kind: exit 2, one error line, no code run. The
    commands' mains run in this process. bidil-replay --model starts a real bidil-drive (the
    loader above) and passes its error line on: one kind shows that. One file also goes through
    a console script, as a user runs it."""
    from models.cli import predict_main
    from models.evaluate import main as eval_main
    from recordings.replay import main as replay_main
    from server.cli import main as drive_main

    marker, files = bad_files(tmp_path, model_file)
    img = tmp_path / "x.jpg"
    img.write_bytes(FRAMES[0])
    sample = str(SAMPLE)
    commands = {
        "bidil-drive": (drive_main, lambda m: [m, "--port", "0"]),
        "bidil-predict": (predict_main, lambda m: [m, str(img)]),
        "bidil-eval": (eval_main, lambda m: [m, "--log", sample]),
    }
    kinds = ("pickle-with-code", "truncated", "other-arch", "other-version")
    runs = [(cmd, name, main, argv(str(files[name]))) for name in kinds for cmd, (main, argv) in commands.items()]
    replay_argv = [sample, "--model", str(files["pickle-with-code"]), "--report", str(tmp_path / "r")]
    runs.append(("bidil-replay", "pickle-with-code", replay_main, replay_argv))
    for cmd, name, main, argv in runs:
        code, err = run_main(main, argv, capsys)
        lines = err.strip().splitlines()
        assert code == 2, (cmd, name, err[-500:])
        assert len(lines) == 1 and "error" in lines[0], (cmd, name, err[-500:])
    r = run_cli("bidil-drive", str(files["pickle-with-code"]), "--port", "0")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "refused" in r.stderr, r.stderr
    assert not marker.exists(), "a model file ran code"


def test_default_bind_is_loopback_and_0000_warns(model_file):
    from server.cli import parse_args

    assert parse_args([]).host == "127.0.0.1"
    with start_server(str(model_file)) as s:
        assert "on http://127.0.0.1:" in s.lines[-1]
        assert not any("WARNING" in line for line in s.lines)
    with start_server(str(model_file), "--host", "0.0.0.0") as s:
        assert any("WARNING" in line and "0.0.0.0" in line for line in s.lines)
        assert drive(s.url, FRAMES[:2])


def test_browser_origin_policy(model_file):
    with start_server(str(model_file), "--allow-origin", "http://dash.example:8080") as s:
        poll = s.http + "/socket.io/?EIO=4&transport=polling"
        assert requests.get(poll, timeout=5).status_code == 200  # no Origin: the simulator, scripts
        assert requests.get(poll, headers={"Origin": s.http}, timeout=5).status_code == 200  # the dashboard
        assert requests.get(poll, headers={"Origin": "http://dash.example:8080"}, timeout=5).status_code == 200
        r = requests.get(poll, headers={"Origin": "http://evil.example"}, timeout=5)
        assert r.status_code == 400
        state = requests.get(s.http + "/api/state", headers={"Origin": "http://evil.example"}, timeout=5)
        assert "Access-Control-Allow-Origin" not in state.headers  # other pages cannot read it
        import websocket

        with pytest.raises(websocket.WebSocketException):
            websocket.create_connection(s.url + "/socket.io/?EIO=4&transport=websocket",
                                        origin="http://evil.example", timeout=5)
    with start_server(str(model_file)) as s:  # default: same origin only
        poll = s.http + "/socket.io/?EIO=4&transport=polling"
        assert requests.get(poll, headers={"Origin": "http://dash.example:8080"}, timeout=5).status_code == 400
