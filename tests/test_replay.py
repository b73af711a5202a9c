"""bidil-replay, the mock simulator, end to end through bidil-drive."""

import csv
import json
import socket
import threading

import cv2
import pytest

from recordings.replay import main as replay_main  # bidil-replay, in process, for its refusals
from tests.conftest import SAMPLE, UDACITY, need, run_cli, run_main, start_server



def summary_of(r):
    assert r.stdout.strip(), r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])  # the last line is the summary


def test_replay_the_sample_with_model(tmp_path, model_file):
    report = tmp_path / "report"
    r = run_cli("bidil-replay", str(SAMPLE), "--model", str(model_file), "--report", str(report))
    assert r.returncode == 0, r.stderr
    s = summary_of(r)
    assert s["frames"] == 150 and s["protocol_errors"] == 0
    assert s["frames_per_s"] > 0 and 0 < s["round_trip_ms_p50"] <= s["round_trip_ms_p99"]
    assert s["steering_mse"] >= s["steering_mae"] ** 2 - 1e-12  # MSE >= MAE^2 always
    assert "frame/s" in r.stderr  # the progress bar
    with open(report / "report.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 150 and {"recorded_steering", "predicted_steering", "round_trip_ms"} <= set(rows[0])
    assert json.loads((report / "summary.json").read_text())["frames"] == 150
    assert cv2.imread(str(report / "steering.png")) is not None


@pytest.mark.parametrize("name", ["lake_curves", "lake_recover"])
@pytest.mark.slow
def test_replay_real_logs(tmp_path, model_file, name):
    r = run_cli("bidil-replay", str(need(UDACITY / name)), "--model", str(model_file),
                "--report", str(tmp_path / name), timeout=300)
    assert r.returncode == 0, r.stderr
    s = summary_of(r)
    assert s["protocol_errors"] == 0 and s["frames"] == {"lake_curves": 585, "lake_recover": 812}[name]


def test_replay_against_a_running_server(tmp_path, model_file):
    with start_server(str(model_file)) as server:
        r = run_cli("bidil-replay", str(SAMPLE), "--url", server.url, "--frames", "20",
                    "--report", str(tmp_path / "r"))
        assert r.returncode == 0, r.stderr
        assert summary_of(r)["frames"] == 20
        server.wait_for_line("disconnected")
        assert any("20 frames, 0 bad" in line for line in server.lines)


def test_a_silent_server_is_a_protocol_error(tmp_path):
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    port = listener.getsockname()[1]
    accepted = []
    threading.Thread(target=lambda: accepted.append(listener.accept()), daemon=True).start()
    r = run_cli("bidil-replay", str(SAMPLE), "--url", f"ws://127.0.0.1:{port}", "--timeout", "1",
                "--report", str(tmp_path / "r"))
    listener.close()
    assert r.returncode == 1, r.stderr
    assert "protocol error" in r.stderr and summary_of(r)["protocol_errors"] == 1


def test_unusable_input_exits_2(tmp_path, model_file, capsys):
    """bidil-replay's main in this process: each refusal comes before a server starts."""
    code, err = run_main(replay_main, [str(tmp_path / "nothing"), "--model", str(model_file)], capsys)
    assert code == 2 and "no driving_log.csv" in err
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("keep")
    code, err = run_main(replay_main, [str(SAMPLE), "--model", str(model_file), "--report", str(full)], capsys)
    assert code == 2 and "not empty" in err and (full / "x").read_text() == "keep"
    code, err = run_main(replay_main, [str(SAMPLE), "--model", str(tmp_path / "none.pt")], capsys)
    assert code == 2 and "no such model" in err


@pytest.mark.slow
def test_replay_tells_the_server_the_recordings_frame_period(tmp_path):
    """Plain replay runs faster than real time: the bidil-drive it starts gets --fixed-dt 1/fps
    (the recording's rate, or --fps), so a stateful model sees the simulator's dt."""
    r = run_cli("bidil-replay", str(SAMPLE), "--model", "--frames", "5", "--report", str(tmp_path / "a"))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "fixed dt 0.067 s" in r.stderr  # the sample is 15 frames/s of simulated time
    r = run_cli("bidil-replay", str(SAMPLE), "--model", "--frames", "5", "--fps", "20", "--report", str(tmp_path / "b"))
    assert r.returncode == 0 and "fixed dt 0.05 s" in r.stderr
