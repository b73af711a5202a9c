"""A stateful server under real conditions (issue 22, item 4): the model's state is never stale.
Through a real bidil-drive with --state keep, the simulator's exact bytes on loopback: a
reconnect, manual mode (the simulator's menu) and a gap of more than STALE_AFTER_S between
frames each start from the zero state, with one log line; a frame right after another ages it."""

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
            steer(c, jpegs[1])
            mark = len(server.lines)
            time.sleep(STALE_AFTER_S + 0.3)        # a pause longer than the rule
            assert steer(c, jpegs[0]) == fresh[0]
            server.wait_for_lines("s gap", since=mark)
            assert steer(c, jpegs[1]) == fresh[1]  # and from there it carries the state again
