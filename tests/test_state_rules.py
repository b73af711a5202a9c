"""A stateful server under real conditions (issue 22, item 4): the model's state is never stale.
Through a real bidil-drive with --state keep, the simulator's exact bytes on loopback: a
reconnect, manual mode (the simulator's menu) and a gap of more than STALE_AFTER_S between
frames each start from the zero state, with one log line; a frame right after another ages it.
The gap is read on the state's clock: the wall clock, the telemetry's sim_time (--sim-clock), or
--fixed-dt's fixed time, which a server's idle second does not change."""

import time

from recordings.sim_client import SimulatorClient
from server import protocol
from server.session import STALE_AFTER_S
from tests.conftest import ROOT, SAMPLE, start_server

FRAMES = sorted((SAMPLE / "IMG").glob("center_*"))[:6]


def steer(client: SimulatorClient, jpeg: bytes) -> float:
    client.send_telemetry(0.0, 0.0, 9.0, jpeg)
    kind, payload = client.recv_reply()
    assert kind == "steer"
    return protocol.parse_number(payload["steering_angle"])[0]


def drive_from_fresh(client: SimulatorClient, jpegs: list[bytes]) -> list[float]:
    return [steer(client, j) for j in jpegs]


def test_reconnect_manual_mode_and_a_long_gap_start_afresh():
    jpegs = [f.read_bytes() for f in FRAMES]
    model = ROOT / "models" / "pretrained" / "cnn_dncp_v2.pt"
    with start_server(str(model), "--state", "keep", "--fixed-dt", "0.05") as server:
        assert any("state keep" in line for line in server.lines)
        with SimulatorClient(server.url) as c:
            c.recv_reply()
            fresh = drive_from_fresh(c, jpegs[:3])
            carried = steer(c, jpegs[0])          # frame 0 again, with three frames of state behind it
        assert carried != fresh[0]                # the state is kept: it changes the answer
        with SimulatorClient(server.url) as c:     # a reconnect: a new drive from the zero state
            c.recv_reply()
            assert drive_from_fresh(c, jpegs[:3]) == fresh
            mark = len(server.lines)
            c.send_manual()                        # the simulator's menu
            assert c.recv_reply()[0] == "manual"
            assert steer(c, jpegs[0]) == fresh[0]  # resumed: from the zero state
            server.wait_for_lines("state reset after manual mode", since=mark)
        with SimulatorClient(server.url) as c:     # --fixed-dt: a simulator that waits for each reply
            c.recv_reply()
            drive_from_fresh(c, jpegs[:3])
            time.sleep(STALE_AFTER_S + 0.3)        # the server idle longer than the rule: no gap in its time
            assert steer(c, jpegs[0]) == carried
        assert not [line for line in server.lines if "s gap" in line]
    with start_server(str(model), "--state", "keep") as server:  # the wall clock, as the Udacity simulator runs
        with SimulatorClient(server.url) as c:
            c.recv_reply()
            first = steer(c, jpegs[0])             # the zero state and the training frame period
            assert first == fresh[0]
            steer(c, jpegs[1])
            mark = len(server.lines)
            time.sleep(STALE_AFTER_S + 0.3)        # a pause longer than the rule
            assert steer(c, jpegs[0]) == first     # from the zero state again
            server.wait_for_lines("s gap", since=mark)


def seconds_model(tmp_path):
    """The shipped weights as a model that counts time in seconds (its LTCs age by the real dt)."""
    from models.checkpoint import load_model, save_model

    net, rec = load_model(ROOT / "models" / "pretrained" / "cnn_dncp_v2.pt")
    return save_model(tmp_path / "seconds.pt", net, preprocess=rec["preprocess"], time_unit="second",
                      nominal_dt_s=1 / 15, provenance={"source": "test"})


def timed_steer(client: SimulatorClient, jpeg: bytes, sim_time_s: float | None) -> tuple[str, float]:
    client.send_telemetry(0.0, 0.0, 9.0, jpeg, sim_time_s=sim_time_s)
    kind, payload = client.recv_reply()
    return kind, protocol.parse_number(payload["steering_angle"])[0]


def test_the_sim_clock_ages_the_state_by_the_telemetry_time(tmp_path):
    """--sim-clock: dt is the difference of the telemetry's sim_time; a gap in simulated time
    ages the state, a gap over STALE_AFTER_S resets it, and a frame without the field is
    answered with the safe control."""
    jpegs = [f.read_bytes() for f in FRAMES[:3]]

    def drive(server, times):
        with SimulatorClient(server.url) as c:
            c.recv_reply()
            return [timed_steer(c, j, t)[1] for j, t in zip(jpegs, times)]

    with start_server(str(seconds_model(tmp_path)), "--sim-clock") as server:
        assert any("state keep" in line and "sim-clock dt" in line for line in server.lines)
        regular = drive(server, [0.0, 1 / 15, 2 / 15])
        assert drive(server, [100.0, 100.0 + 1 / 15, 100.0 + 2 / 15]) == regular  # only the differences count
        late = drive(server, [0.0, 1 / 15, 1 / 15 + 0.4])                        # the third frame 0.4 s late
        assert late[:2] == regular[:2] and late[2] != regular[2]
        with SimulatorClient(server.url) as c:
            c.recv_reply()
            fresh = timed_steer(c, jpegs[2], 0.0)[1]                               # frame 2 from the zero state
        mark = len(server.lines)
        stalled = drive(server, [0.0, 1 / 15, 1 / 15 + STALE_AFTER_S + 0.5])
        assert stalled[2] == fresh
        server.wait_for_lines("s gap", since=mark)
        with SimulatorClient(server.url) as c:
            c.recv_reply()
            assert timed_steer(c, jpegs[0], None) == ("steer", 0.0)
        server.wait_for_lines("no field 'sim_time'", since=mark)


def test_sim_clock_and_fixed_dt_are_refused_together():
    from tests.conftest import run_cli

    r = run_cli("bidil-drive", "--sim-clock", "--fixed-dt", "0.05", "--port", "0")
    assert r.returncode == 2 and "give one" in r.stderr
