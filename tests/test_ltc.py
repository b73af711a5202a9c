import pytest
import torch

from models.ltc import LtcCell, _UnfoldedOde
from models.nets import ARCHITECTURES
from models.wiring import ncp_wiring

ncps_torch = pytest.importorskip("ncps.torch")
ncps_wirings = pytest.importorskip("ncps.wirings")

ALL_NCPS = sorted({p for cfg in ARCHITECTURES.values() for p in cfg["ncps"]})


def pair(params, seed=0):
    """Our cell and ncps' LTCCell with identical (randomly perturbed) weights."""
    torch.manual_seed(seed)
    ours = LtcCell(ncp_wiring(100, *params))
    with torch.no_grad():  # move the affine maps off identity so they are exercised
        ours.input_w.normal_(1.0, 0.3)
        ours.input_b.normal_(0.0, 0.3)
        ours.output_w.normal_(1.0, 0.3)
        ours.output_b.normal_(0.0, 0.3)
    w = ncps_wirings.NCP(*params)
    ref = ncps_torch.LTCCell(w, in_features=100)  # explicit constraints, as the paper's keras-ncp
    ref.load_state_dict(ours.state_dict())
    return ours, ref


def ncps_sequence(ref, x, dt):
    h = torch.zeros(x.shape[0], ref.state_size, dtype=x.dtype)
    ys = []
    for t in range(x.shape[1]):
        y, h = ref(x[:, t], h, dt[:, t : t + 1])
        ys.append(y)
    return torch.stack(ys, 1), h


@pytest.mark.parametrize("params", ALL_NCPS)
def test_sequence_matches_ncps_with_mixed_dt(params):
    ours, ref = pair(params)
    g = torch.Generator().manual_seed(1)
    x = torch.randn(5, 32, 100, generator=g)
    dt = torch.rand(5, 32, generator=g) * 1.5 + 0.05  # every sample and step has its own dt
    y_ref, h_ref = ncps_sequence(ref, x, dt)
    y, h = ours.sequence(x, None, dt)
    assert y.shape == (5, 32, 1)
    assert torch.allclose(y, y_ref, atol=1e-5, rtol=0)
    assert torch.allclose(h, h_ref, atol=1e-5, rtol=0)


@pytest.mark.parametrize("params", ALL_NCPS[:2])
def test_gradients_match_ncps(params):
    ours, ref = pair(params)
    g = torch.Generator().manual_seed(2)
    x = torch.randn(4, 16, 100, generator=g)
    dt = torch.rand(4, 16, generator=g) + 0.5
    ours.sequence(x, None, dt)[0].square().sum().backward()
    ncps_sequence(ref, x, dt)[0].square().sum().backward()
    for name, p in ours.named_parameters():
        q = dict(ref.named_parameters())[name]
        assert torch.allclose(p.grad, q.grad, atol=1e-4, rtol=1e-3), name


def test_single_steps_equal_a_sequence():
    ours, _ = pair(ALL_NCPS[0])
    x = torch.randn(3, 8, 100)
    dt = torch.rand(3, 8) + 0.1
    y_seq, h_seq = ours.sequence(x, None, dt)
    h = None
    for t in range(8):
        y, h = ours(x[:, t], h, dt[:, t])
        assert torch.allclose(y, y_seq[:, t], atol=1e-6)
    assert torch.allclose(h, h_seq, atol=1e-6)


def test_dt_changes_the_answer_and_state_starts_at_zero():
    ours, _ = pair(ALL_NCPS[0])
    x = torch.randn(2, 100)
    y1, h1 = ours(x, None, 1.0)
    y2, _ = ours(x, None, 0.1)
    assert not torch.allclose(y1, y2)
    y0, _ = ours(x, ours.initial_state(2), 1.0)
    assert torch.equal(y0, y1)
    assert torch.count_nonzero(ours.initial_state(2)) == 0


def test_hand_written_backward_passes_gradcheck():
    g = torch.Generator().manual_seed(0)
    b, t, n, e = 3, 4, 5, 7
    src = torch.randint(0, n, (e,), generator=g)
    onehot = torch.zeros(n, e, dtype=torch.float64)
    onehot[src, torch.arange(e)] = 1
    args = [torch.rand(b, n, generator=g, dtype=torch.float64),
            torch.rand(b, t, n, generator=g, dtype=torch.float64),
            torch.rand(b, t, n, generator=g, dtype=torch.float64) + 2,
            torch.rand(b, t, n, generator=g, dtype=torch.float64) + 1,
            torch.rand(e, generator=g, dtype=torch.float64) * 5,
            torch.randn(e, generator=g, dtype=torch.float64),
            torch.rand(e, 2 * n, generator=g, dtype=torch.float64)]
    args = [a.requires_grad_() for a in args]
    assert torch.autograd.gradcheck(lambda *a: _UnfoldedOde.apply(*a, onehot, 6), args)


def test_weight_constraints_keep_parameters_non_negative():
    cell = LtcCell(ncp_wiring(100, *ALL_NCPS[0]))
    with torch.no_grad():
        for name in ("gleak", "cm", "w", "sensory_w", "vleak"):
            getattr(cell, name).fill_(-1.0)
    cell.apply_weight_constraints()
    for name in ("gleak", "cm", "w", "sensory_w"):
        assert (getattr(cell, name) >= 0).all(), name
    assert (cell.vleak == -1.0).all()  # reversal potentials may be negative
