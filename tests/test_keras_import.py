
import numpy as np
import pytest
import torch

from models.checkpoint import load_model
from models.keras_import import KerasImportError, import_keras
from models.nets import ARCHITECTURES
from tests.conftest import KERAS_REFERENCE, UDACITY, checkpoint_file, need, run_cli


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_imported_models_reproduce_keras(arch):
    ref = np.load(need(KERAS_REFERENCE))
    net, provenance = import_keras(checkpoint_file(arch))
    assert net.arch == arch and provenance["source"] == "keras-h5"
    with torch.no_grad():
        y, _ = net.step(torch.from_numpy(ref["inputs_yuv_hwc"]))
    assert np.abs(y.numpy() - ref[f"out_{arch}"][:, 0]).max() <= 1e-4


def test_import_then_predict_from_jpegs(tmp_path):
    ref = np.load(need(KERAS_REFERENCE))
    out = tmp_path / "v2.pt"
    r = run_cli("bidil-import", str(checkpoint_file("cnn_dncp_v2")), "-o", str(out))
    assert r.returncode == 0, r.stderr
    _, rec = load_model(out)
    assert rec["time_unit"] == "frame" and rec["provenance"]["file"].startswith("cnn_dncp_v2")
    images = [str(need(UDACITY / "lake_curves" / "IMG" / str(n))) for n in ref["image_names"]]
    r = run_cli("bidil-predict", str(out), *images, "--state", "reset")
    assert r.returncode == 0, r.stderr
    rows = [line.rsplit(",", 1) for line in r.stdout.strip().splitlines()]
    assert [f for f, _ in rows] == images
    got = np.array([float(s) for _, s in rows])
    assert np.abs(got - ref["out_cnn_dncp_v2"][:, 0]).max() <= 1e-4
    # keep carries the state: the first frame is the same, later ones differ
    r = run_cli("bidil-predict", str(out), *images, "--state", "keep")
    kept = np.array([float(line.rsplit(",", 1)[1]) for line in r.stdout.strip().splitlines()])
    assert kept[0] == pytest.approx(got[0], abs=1e-6)
    assert np.abs(kept[1:] - got[1:]).max() > 1e-3
    # the file is never overwritten without --force
    r = run_cli("bidil-import", str(checkpoint_file("cnn_dncp_v2")), "-o", str(out))
    assert r.returncode == 2 and "exists" in r.stderr


def test_not_a_checkpoint(tmp_path):
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"nope")
    with pytest.raises(KerasImportError, match="not an HDF5"):
        import_keras(bad)
    r = run_cli("bidil-import", str(bad), "-o", str(tmp_path / "y.pt"))
    assert r.returncode == 2 and r.stderr.startswith("error:")
