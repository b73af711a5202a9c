import pytest
import torch

from models.nets import ARCHITECTURES, DriveNet


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_sequence_and_step_agree(arch):
    torch.manual_seed(0)
    net = DriveNet(arch).eval()
    frames = torch.rand(2, 5, 66, 200, 3) * 255
    dt = torch.rand(2, 5) + 0.5
    y_seq, state_seq = net(frames, None, dt)
    assert y_seq.shape == (2, 5)
    state = None
    for t in range(5):
        y, state = net.step(frames[:, t], state, dt[:, t])
        assert torch.allclose(y, y_seq[:, t], atol=1e-5)
    assert len(state) == len(ARCHITECTURES[arch]["ncps"])
    for a, b in zip(state, state_seq):
        assert torch.allclose(a, b, atol=1e-5)


def test_the_cnn_has_no_state_and_ncp_models_do():
    assert DriveNet("cnn").initial_state(3) == ()
    (h,) = DriveNet("cnn_ncp").initial_state(3)
    assert h.shape == (3, 21)
    left, right = DriveNet("cnn_dncp_v2").initial_state(1)
    assert (left.shape, right.shape) == ((1, 17), (1, 21))


def test_layer_shapes_follow_the_paper():
    net = DriveNet("cnn")
    convs = [m for m in net.trunk if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (24, (5, 5), (2, 2)), (36, (5, 5), (2, 2)), (48, (5, 5), (2, 2)), (64, (3, 3), (1, 1)), (64, (3, 3), (1, 1))]
    assert net.features.in_features == 64 * 1 * 18
    assert [m.out_features for m in net.head if isinstance(m, torch.nn.Linear)] == [50, 10, 1]
    v4 = DriveNet("cnn_dncp_v4")
    assert sum(isinstance(m, torch.nn.MaxPool2d) for m in v4.trunk) == 2
    assert v4.features.in_features == 576


def test_input_size_follows_the_preprocessing_spec():
    net = DriveNet("cnn_dncp_v2", input_hw=(80, 120)).eval()
    y, _ = net(torch.rand(1, 2, 80, 120, 3) * 255)
    assert y.shape == (1, 2)


def test_unknown_architecture_is_named():
    with pytest.raises(ValueError, match="unknown architecture 'pilotnet'"):
        DriveNet("pilotnet")


@pytest.mark.parametrize("arch", ["cnn", "cnn_dncp_v2"])
def test_a_bins_head_gives_logits_to_training_and_steering_to_driving(arch):
    torch.manual_seed(0)
    net = DriveNet(arch, bins=21).eval()
    frames = torch.rand(2, 3, 66, 200, 3) * 255
    out, state = net(frames, None, 1.0)
    assert out.shape == (2, 3, 21)
    assert [w.motor_size for w in net.wirings] == [21] * len(net.wirings)
    steering, _ = net.step(frames[:, 0], None, 1.0)
    assert steering.shape == (2,) and torch.allclose(steering, net.steering(out[:, 0]), atol=1e-6)
    assert (steering.abs() <= 1).all()
    # the loss falls as the logits move toward the label's bins
    labels = torch.full((2, 3), 0.6)
    sharp = -0.5 * ((labels.unsqueeze(-1) - net.centres) / 0.1) ** 2
    assert net.loss(sharp, labels) < net.loss(torch.zeros_like(sharp), labels) < net.loss(-sharp, labels)


def test_the_bins_readouts_mean_and_mode():
    net = DriveNet("cnn", bins=21)
    c = net.centres
    one = -0.5 * ((torch.tensor([[0.33], [-0.8]]) - c) / 0.1) ** 2  # soft labels' logits: the label comes back
    assert torch.allclose(net.steering(one), torch.tensor([0.33, -0.8]), atol=0.005)
    # two modes, 0.8 the likelier: the mean falls between them, the mode keeps the larger
    two = torch.log(0.6 * torch.exp(-0.5 * ((c - 0.8) / 0.1) ** 2) + 0.4 * torch.exp(-0.5 * (c / 0.1) ** 2))
    mean = float(net.steering(two))
    net.readout = "mode"
    assert 0.4 < mean < 0.6 and float(net.steering(two)) == pytest.approx(0.8, abs=0.01)


def test_bad_bins_are_refused():
    for bins, readout in ((1, "mean"), (-2, "mean"), (21, "median")):
        with pytest.raises(ValueError, match="bins must be"):
            DriveNet("cnn", bins=bins, readout=readout)
