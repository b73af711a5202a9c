"""bidil-drive end to end over real loopback websockets: the simulator's exact bytes, a modern
python-socketio client, bad input, concurrent sessions, recording, logging and start-up errors."""

import base64
import threading
import time

import pytest
import requests
import socketio
import torch

from models.checkpoint import load_model, save_model
from recordings.logs.driving_log import read_driving_log
from recordings.sim_client import SimulatorClient
from server import protocol
from tests.conftest import UDACITY, need, run_cli, start_server, synthetic_jpeg

FRAMES = [synthetic_jpeg(i) for i in range(24)]


def check_steer(kind, payload, mark="."):
    assert kind == "steer"
    assert set(payload) == {"steering_angle", "throttle"}
    steering, m1 = protocol.parse_number(payload["steering_angle"])
    throttle, m2 = protocol.parse_number(payload["throttle"])
    assert -1.0 <= steering <= 1.0 and -1.0 <= throttle <= 1.0
    if "," in payload["steering_angle"] or "." in payload["steering_angle"]:
        assert m1 == mark
    return steering, throttle


@pytest.fixture(scope="module")
def server(model_file):
    with start_server(str(model_file), "--stats-every", "0.5", "--state", "keep") as s:
        yield s


def drive(url, frames, speeds=None, mark=".", sim_clock=False):
    """One lock-step loop of the simulator's bytes (with sim_clock, each frame's sim_time 1/15 s
    after the last); returns the steer replies (after the connect one)."""
    out = []
    with SimulatorClient(url) as c:
        check_steer(*c.recv_reply())  # the steer sent on connect
        for i, jpeg in enumerate(frames):
            c.send_telemetry(0.0, 0.0, 5.0 if speeds is None else speeds[i], jpeg, mark,
                             sim_time_s=i / 15 if sim_clock else None)
            out.append(check_steer(*c.recv_reply(), mark=mark))
    return out


def test_simulator_bytes_drive_300_real_frames(server):
    log = read_driving_log(need(UDACITY / "lake_curves"))
    frames = log.frames[:300]
    assert len(frames) == 300
    with SimulatorClient(server.url) as c:
        assert c.open_packet.startswith('0{"sid"')
        sent = replies = manual = 0
        # the simulator fires two telemetries at open; with the server's connect steer, three
        # request/response loops run interleaved on the connection from then on
        for f in frames[:2]:
            c.send_telemetry(f.steering * 25, f.throttle, f.speed_mph, f.center.read_bytes())
            sent += 1
        i = 2
        while replies < 301 + manual:
            kind, payload = c.recv_reply()
            replies += 1
            if kind == "manual":
                assert payload == {}
                continue
            check_steer(kind, payload)
            if i < len(frames):
                if i % 60 == 0:  # the user touched W: null telemetry in between
                    c.send_manual()
                    manual += 1
                f = frames[i]
                c.send_telemetry(f.steering * 25, f.throttle, f.speed_mph, f.center.read_bytes())
                sent += 1
                i += 1
        assert sent == 300 and manual == 4
        assert c.pongs >= 1  # the server answered the client's Engine.IO ping
        assert len(protocol.telemetry_message(0, 0, 0, "x" * 2000)) > protocol.FRAGMENT_BYTES  # fragmented
    line = server.wait_for_line("disconnected")
    assert "300 frames, 0 bad, 4 manual" in line


def test_every_message_is_split_at_1016_bytes(server):
    sizes = []
    with SimulatorClient(server.url) as c:
        original = c.ws.send_frame
        c.ws.send_frame = lambda frame: (sizes.append((frame.opcode, frame.fin, len(frame.data))), original(frame))[1]
        c.recv_reply()
        c.send_telemetry(0.0, 0.0, 1.0, FRAMES[0])
        check_steer(*c.recv_reply())
    telemetry = [s for s in sizes if s[0] in (0, 1)]  # data frames; the ping went out before the patch
    assert len(telemetry) > 3
    assert telemetry[0][:2] == (1, 0) and all(op == 0 for op, _, _ in telemetry[1:])
    assert all(n == 1016 for _, _, n in telemetry[:-1]) and telemetry[-1][1] == 1


def test_empty_object_is_manual_too(server):
    with SimulatorClient(server.url) as c:
        c.recv_reply()
        c.send_manual(empty_object=True)
        assert c.recv_reply() == ("manual", {})


def test_comma_decimal_locale_gets_commas_back(server):
    with SimulatorClient(server.url) as c:
        c.recv_reply()
        c.send_telemetry(-3.125, 0.5, 12.5, FRAMES[0], mark=",")
        kind, payload = c.recv_reply()
        assert "," in payload["steering_angle"] and "." not in payload["steering_angle"]
        check_steer(kind, payload, mark=",")


def test_python_socketio_client(server):
    for transports in (["websocket"], ["polling", "websocket"]):
        sio = socketio.Client()
        got = []
        ready = threading.Event()

        @sio.on("steer")
        def on_steer(data):
            got.append(data)
            ready.set()

        sio.connect(server.http, transports=transports, wait_timeout=10)
        assert ready.wait(10)
        for jpeg in FRAMES:
            ready.clear()
            sio.emit("telemetry", {"steering_angle": "0.0000", "throttle": "0.0000", "speed": "4.0000",
                                   "image": base64.b64encode(jpeg).decode()})
            assert ready.wait(10)
        assert len(got) == len(FRAMES) + 1
        for payload in got:
            check_steer("steer", payload)
        sio.disconnect()


BAD = {
    "invalid base64": {"steering_angle": "0", "throttle": "0", "speed": "1", "image": "!!not base64!!"},
    "non-JPEG data": {"steering_angle": "0", "throttle": "0", "speed": "1",
                      "image": base64.b64encode(b"\x89PNG not really" * 50).decode()},
    "wrong image size": {"steering_angle": "0", "throttle": "0", "speed": "1",
                         "image": base64.b64encode(synthetic_jpeg(1, size=(100, 50))).decode()},
    "missing field": {"steering_angle": "0", "throttle": "0", "image": base64.b64encode(FRAMES[0]).decode()},
    "non-numeric field": {"steering_angle": "left", "throttle": "0", "speed": "1",
                          "image": base64.b64encode(FRAMES[0]).decode()},
    "telemetry not an object": [1, 2, 3],
    "oversized payload": {"steering_angle": "0", "throttle": "0", "speed": "1",
                          "image": "A" * (protocol.MAX_IMAGE_CHARS + 100)},
}
REASON = {"invalid base64": "base64", "non-JPEG data": "not a JPEG", "wrong image size": "100x50",
          "missing field": "'speed' missing", "non-numeric field": "not a number",
          "telemetry not an object": "object", "oversized payload": "limit"}


def test_bad_input_is_answered_and_never_fatal(sim_clock_server):
    server = sim_clock_server
    alone = drive(server.url, FRAMES[:8], sim_clock=True)
    healthy_replies = []
    healthy = threading.Thread(target=lambda: healthy_replies.extend(drive(server.url, FRAMES[:8], sim_clock=True)))
    with SimulatorClient(server.url) as c:
        c.recv_reply()
        healthy.start()
        for name, payload in BAD.items():
            mark = len(server.lines)
            c.send_text(protocol.encode_event("telemetry", payload))
            kind, reply = c.recv_reply()
            assert check_steer(kind, reply) == (0.0, 0.0), name
            deadline = time.monotonic() + 5
            while not [l for l in server.log_since(mark) if "bad telemetry" in l] and time.monotonic() < deadline:
                time.sleep(0.02)
            warnings = [l for l in server.log_since(mark) if "WARNING" in l]
            assert len(warnings) == 1, (name, warnings)
            assert REASON[name] in warnings[0], (name, warnings[0])
        c.send_text('42["telemetry"]')  # no payload at all
        assert check_steer(*c.recv_reply()) == (0.0, 0.0)
        c.send_text('42["telemetry",' + "[" * 5000 + "]" * 5000 + "]")  # deeply nested JSON
        assert check_steer(*c.recv_reply()) == (0.0, 0.0)
        c.send_telemetry(0.0, 0.0, 5.0, FRAMES[0], sim_time_s=0.0)  # and it still drives
        assert check_steer(*c.recv_reply()) != (0.0, 0.0)
        healthy.join(30)
    assert healthy_replies == alone  # the healthy connection got exactly what it gets alone
    assert server.proc.poll() is None
    assert requests.get(server.http + "/healthz", timeout=5).json()["status"] == "ok"


def test_a_model_that_returns_nan(tmp_path, model_file):
    net, rec = load_model(model_file)
    with torch.no_grad():
        net.ncps[0].output_b.fill_(float("nan"))
    bad = save_model(tmp_path / "nan.pt", net)
    with start_server(str(bad)) as s:
        with SimulatorClient(s.url) as c:
            c.recv_reply()
            for jpeg in FRAMES[:3]:
                c.send_telemetry(0.0, 0.0, 5.0, jpeg)
                assert check_steer(*c.recv_reply()) == (0.0, 0.0)
        nan_lines = s.wait_for_lines("model returned NaN", 3)
        assert len(nan_lines) == 3 and all("WARNING" in line for line in nan_lines)


def test_two_simulators_never_share_state(server):
    a_frames, b_frames = FRAMES[:12], FRAMES[12:24]
    a_alone, b_alone = drive(server.url, a_frames), drive(server.url, b_frames)
    # state mattered: keep-state replies differ from what a fresh state would give
    a_fresh = [drive(server.url, [f])[0] for f in a_frames[:4]]
    assert a_alone[:4] != a_fresh
    results = {}
    with SimulatorClient(server.url) as a, SimulatorClient(server.url) as b:
        a.recv_reply()
        b.recv_reply()
        ra, rb = [], []
        for fa, fb in zip(a_frames, b_frames):  # strictly interleaved on the server
            a.send_telemetry(0.0, 0.0, 5.0, fa)
            b.send_telemetry(0.0, 0.0, 5.0, fb)
            ra.append(check_steer(*a.recv_reply()))
            rb.append(check_steer(*b.recv_reply()))
        results["a"], results["b"] = ra, rb
    assert results["a"] == a_alone and results["b"] == b_alone


def test_reset_state_mode_is_stateless(model_file):
    with start_server(str(model_file), "--state", "reset") as s:
        with SimulatorClient(s.url) as c:
            c.recv_reply()
            steers = []
            for _ in range(3):
                c.send_telemetry(0.0, 0.0, 9.0, FRAMES[0])
                steers.append(check_steer(*c.recv_reply())[0])
    assert steers[0] == steers[1] == steers[2]


def test_logging_lines(server):
    mark = len(server.lines)
    drive(server.url, FRAMES[:3])
    with SimulatorClient(server.url) as c:
        c.recv_reply()
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:  # 0.5 s report period
            c.send_telemetry(0.0, 0.0, 5.0, FRAMES[0])
            c.recv_reply()
    server.wait_for_line("frames/s")
    lines = server.log_since(mark)
    assert sum("connected from 127.0.0.1" in l for l in lines) == 2
    assert sum("disconnected" in l for l in lines) >= 1
    report = [l for l in lines if "frames/s" in l][0]
    assert "p50" in report and "p99" in report
    start = server.lines[0]
    assert "cnn_dncp_v2" in start and "device cpu" in start and "127.0.0.1" in start


@pytest.mark.slow
def test_record_then_read_back(tmp_path, model_file):
    rec = tmp_path / "drive"
    with start_server(str(model_file), "--record", str(rec)) as s:
        replies = drive(s.url, FRAMES[:10], speeds=[float(i) for i in range(10)])
    log = read_driving_log(rec)
    assert len(log) == 10
    for f, (steering, throttle), speed in zip(log.frames, replies, range(10)):
        assert f.steering == pytest.approx(steering, abs=1e-6)
        assert f.throttle == pytest.approx(throttle, abs=1e-6)
        assert f.brake == 0.0 and f.speed_mph == pytest.approx(speed)
        assert f.center.name.startswith("center_") and f.timestamp_s is not None
    # an existing recording is added to, and the log says so
    with start_server(str(model_file), "--record", str(rec)) as s:
        drive(s.url, FRAMES[:2])
        assert any("adding to the existing recording of 10 rows" in l for l in s.lines)
    assert len(read_driving_log(rec)) == 12
    # a non-empty folder that is not a recording is refused
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    r = run_cli("bidil-drive", str(model_file), "--record", str(other), "--port", "0")
    assert r.returncode == 2 and "refusing" in r.stderr
    assert (other / "notes.txt").read_text() == "keep me"


def test_start_up_errors(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"junk")
    r = run_cli("bidil-drive", str(bad), "--port", "0")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = run_cli("bidil-drive", str(tmp_path / "none.pt"), "--port", "0")
    assert r.returncode == 2 and "no such model file" in r.stderr


def test_auto_state_mode_follows_how_the_model_was_trained(tmp_path, model_file):
    from models.policy import default_state_mode

    net, rec = load_model(model_file)
    assert rec["time_unit"] == "frame" and default_state_mode(rec) == "reset"
    seq = save_model(tmp_path / "seq.pt", net, time_unit="second", nominal_dt_s=0.07)
    assert default_state_mode(load_model(seq)[1]) == "keep"
    for path, mode in ((model_file, "reset"), (seq, "keep")):
        with start_server(str(path)) as s:
            assert f"state {mode}" in s.lines[-1]


def test_without_model_it_serves_the_shipped_default():
    from models.defaults import DEFAULT_MODEL

    assert DEFAULT_MODEL.name == "cnn_dncp_v2.pt" and DEFAULT_MODEL.exists()
    with start_server() as s:
        assert "pretrained/cnn_dncp_v2.pt (cnn_dncp_v2" in s.lines[-1] and "state keep" in s.lines[-1]
        assert drive(s.url, FRAMES[:3])
