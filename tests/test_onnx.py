"""bidil-export: the stateful step in onnxruntime equals the torch step within 1e-5 over 100
real frames with the state carried, for all six architectures; bidil-drive serves it."""

import cv2
import numpy as np
import pytest
import torch

from models.checkpoint import load_model
from models.nets import ARCHITECTURES
from models.onnx_step import OnnxNet, export_onnx
from models.onnx_step import main as export_main  # bidil-export, in process, for its refusal
from models.policy import DrivePolicy
from recordings.logs.driving_log import read_driving_log
from tests.conftest import ROOT, SAMPLE, UDACITY, need, run_cli, run_main, start_server
from tests.test_server import FRAMES, drive

pytest.importorskip("onnxruntime", reason="the onnx extra is not installed (pip install -e '.[onnx]')")
PRETRAINED = ROOT / "models" / "pretrained"
STEPS = 100


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """Each shipped architecture's model file and its ONNX export (exported once per module)."""
    out = tmp_path_factory.mktemp("onnx")
    made = {}

    def get(arch):
        if arch not in made:
            net, rec = load_model(PRETRAINED / f"{arch}.pt")
            made[arch] = (net, rec, export_onnx(net, rec, out / f"{arch}.onnx"))
        return made[arch]

    return get


def rgb_frames(source: str) -> list[np.ndarray]:
    log = read_driving_log(SAMPLE if source == "sample" else need(UDACITY / source))
    frames = [cv2.cvtColor(cv2.imread(str(f.center)), cv2.COLOR_BGR2RGB) for f in log.frames[:STEPS]]
    return (frames * (STEPS // len(frames) + 1))[:STEPS]


@pytest.mark.parametrize("source", ["sample", "lake_curves"])
@pytest.mark.parametrize("arch", list(ARCHITECTURES))
def test_onnx_step_equals_torch_over_100_frames_with_state(exports, arch, source):
    net, rec, path = exports(arch)
    frames = rgb_frames(source)
    rng = np.random.default_rng(0)
    elapsed = rng.uniform(0.03, 0.12, STEPS)  # a real drive's uneven frame times
    # a carried state also for "frame" models: the exported step must carry it either way
    torch_policy = DrivePolicy(net, rec, "keep")
    onnx_policy = DrivePolicy(OnnxNet(path), rec, "keep")
    worst_y = worst_h = 0.0
    for frame, dt in zip(frames, elapsed):
        with torch.no_grad():
            a = torch_policy.step(frame, dt)
        b = onnx_policy.step(frame, dt)
        worst_y = max(worst_y, abs(a - b))
        for ha, hb in zip(torch_policy.state, onnx_policy.state):
            worst_h = max(worst_h, float((ha - hb).abs().max()))
    assert worst_y <= 1e-5 and worst_h <= 1e-5, (worst_y, worst_h)
    if ARCHITECTURES[arch]["ncps"]:
        assert any(float(h.abs().max()) > 1e-3 for h in onnx_policy.state)  # the state did move


@pytest.mark.slow
def test_export_metadata_and_cli(tmp_path, capsys):
    import json

    import onnx

    out = tmp_path / "v2.onnx"
    r = run_cli("bidil-export", str(PRETRAINED / "cnn_dncp_v2.pt"), "-o", str(out), timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "inputs frame, dt, state_0, state_1" in r.stdout
    model = onnx.load(out)
    meta = json.loads({p.key: p.value for p in model.metadata_props}["bidil_record"])
    rec = load_model(PRETRAINED / "cnn_dncp_v2.pt")[1]
    assert meta["preprocess"] == rec["preprocess"] and meta["time_unit"] == rec["time_unit"]
    assert meta["wirings"] == rec["wirings"] and meta["arch"] == "cnn_dncp_v2"
    assert [i.name for i in model.graph.input] == ["frame", "dt", "state_0", "state_1"]
    code, err = run_main(export_main, [str(PRETRAINED / "cnn_dncp_v2.pt"), "-o", str(out)], capsys)  # in process
    assert code == 2 and "exists" in err  # nothing overwritten


def test_bidil_drive_serves_both_backends_alike(exports, tmp_path):
    _, _, path = exports("cnn_dncp_v2")
    replies = {}
    for backend, model in (("torch", PRETRAINED / "cnn_dncp_v2.pt"), ("onnxruntime", path)):
        # the same simulated frame period for both: the default ages its state by the time between frames
        with start_server(str(model), "--backend", backend, "--state", "keep", "--fixed-dt", "0.0667") as s:
            assert f"backend {backend}, 1 thread," in s.lines[0]
            replies[backend] = drive(s.url, FRAMES[:8])
    for (sa, ta), (sb, tb) in zip(replies["torch"], replies["onnxruntime"]):
        assert sa == pytest.approx(sb, abs=2e-4) and ta == pytest.approx(tb, abs=1e-3)


def test_backend_errors_are_one_line(exports, tmp_path):
    _, _, path = exports("cnn_dncp_v2")
    r = run_cli("bidil-drive", str(path), "--backend", "torch")
    assert r.returncode == 2 and "served with --backend onnxruntime" in r.stderr
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a graph")
    r = run_cli("bidil-drive", str(junk))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "junk.onnx" in r.stderr
    r = run_cli("bidil-drive", "--threads", "0")
    assert r.returncode == 2 and "--threads" in r.stderr
