import json

import numpy as np
import pytest

from models.nets import ARCHITECTURES
from models.wiring import Wiring, ncp_wiring
from tests.conftest import checkpoint_file

ncps_wirings = pytest.importorskip("ncps.wirings")

ALL_NCPS = sorted({p for cfg in ARCHITECTURES.values() for p in cfg["ncps"]})


@pytest.mark.parametrize("params", ALL_NCPS + [(10, 10, 8, 6, 6, 4, 6), (20, 6, 2, 3, 5, 0, 4)])
@pytest.mark.parametrize("seed", [22222, 1])
def test_same_adjacency_as_ncps(params, seed):
    ours = ncp_wiring(100, *params, seed=seed)
    ref = ncps_wirings.NCP(*params, seed=seed)
    ref.build(100)
    assert np.array_equal(ours.adjacency, ref.adjacency_matrix)
    assert np.array_equal(ours.sensory_adjacency, ref.sensory_adjacency_matrix)
    assert ours.motor_size == ref.output_dim


@pytest.mark.parametrize("arch", [a for a in ARCHITECTURES if a != "cnn"])
def test_default_seed_reproduces_the_authors_adjacency(arch):
    h5py = pytest.importorskip("h5py")
    with h5py.File(checkpoint_file(arch)) as f:
        layers = json.loads(f.attrs["model_config"])["config"]["layers"]
    cells = [l["config"]["cell"]["config"] for l in layers if l["class_name"] == "RNN"]
    for cell, params in zip(cells, ARCHITECTURES[arch]["ncps"], strict=True):
        w = ncp_wiring(100, *params)
        assert np.array_equal(w.adjacency, cell["adjacency_matrix"])
        assert np.array_equal(w.sensory_adjacency, cell["sensory_adjacency_matrix"])


def test_wiring_is_data_round_trip():
    w = ncp_wiring(100, 9, 7, 1, 4, 4, 4, 6)
    assert Wiring.from_dict(json.loads(json.dumps(w.to_dict()))) == w


def test_invalid_wirings_are_refused():
    with pytest.raises(ValueError, match="motor fanin"):
        ncp_wiring(100, 3, 5, 1, 2, 2, 1, 6)
    with pytest.raises(ValueError, match="-1, 0 or 1"):
        Wiring(np.full((3, 3), 2), np.zeros((4, 3), dtype=int), 1)
