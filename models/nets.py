"""The paper's six networks: one builder and a table of configs.

Every network maps preprocessed frames (..., H, W, 3), 0..255 as float or uint8, to normalised steering.
The same interface serves all of them:

    y, state = net(frames (B, T, H, W, 3), state, dt (B, T))   # sequences, for training
    y, state = net.step(frame (B, H, W, 3), state, dt (B,))     # one frame, for serving

``state`` is a tuple with one (B, units) tensor per NCP (empty for the plain CNN); ``None``
means the zero state. dt is in the model's time unit.

A network with ``bins`` > 0 predicts a distribution over steering instead of its mean: ``bins``
logits over bin centres evenly spaced on [-1, 1] (one motor neuron per bin in each NCP, their
logits averaged), trained with soft labels (a Gaussian of one bin's width around the label), and
read out as ``readout`` says: "mean", the distribution's expectation, or "mode", the expectation
over the most likely bin and its two neighbours. Training calls ``forward``/``decide``, which
return the head's raw output, and ``loss``; everything that drives calls ``step`` (or
``steering`` on that raw output), which gives normalised steering whatever the head.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from models.ltc import LtcCell, run_cells
from models.wiring import DEFAULT_SEED, Wiring, ncp_wiring

# Trunk layers: ("conv", filters, kernel, stride) | ("pool", size) | ("dropout", rate).
PILOTNET = [("conv", 24, 5, 2), ("conv", 36, 5, 2), ("conv", 48, 5, 2),
            ("conv", 64, 3, 1), ("conv", 64, 3, 1), ("dropout", 0.5)]
LIGHT = [("conv", 24, 5, 2), ("pool", 2), ("conv", 48, 5, 2), ("pool", 2),
         ("conv", 64, 3, 1), ("dropout", 0.5)]

# NCP: (inter, command, motor, sensory_fanout, inter_fanout, recurrent_command_synapses, motor_fanin)
ARCHITECTURES: dict[str, dict] = {
    "cnn": {"trunk": PILOTNET, "ncps": []},
    "cnn_ncp": {"trunk": PILOTNET, "ncps": [(12, 8, 1, 4, 4, 4, 6)]},
    "cnn_dncp": {"trunk": PILOTNET, "ncps": [(3, 5, 1, 2, 2, 1, 2), (4, 6, 1, 2, 2, 2, 2)]},
    "cnn_dncp_v2": {"trunk": PILOTNET, "ncps": [(9, 7, 1, 4, 4, 4, 6), (12, 8, 1, 4, 4, 4, 6)]},
    "cnn_dncp_v3": {"trunk": PILOTNET, "ncps": [(12, 8, 1, 4, 4, 4, 6), (5, 3, 1, 4, 2, 2, 2)]},
    "cnn_dncp_v4": {"trunk": LIGHT, "ncps": [(12, 8, 1, 4, 4, 4, 6), (5, 3, 1, 4, 2, 2, 2)]},
}
FEATURES = 100  # width of the dense layer that feeds the NCPs (and the CNN's head)
CNN_HEAD = [50, 10]
READOUTS = ("mean", "mode")

State = tuple[torch.Tensor, ...]


def default_wirings(arch: str, seed: int = DEFAULT_SEED, bins: int = 0) -> list[Wiring]:
    """The wirings the authors' code builds for `arch` (seeded like ``ncps.wirings.NCP``); with
    `bins`, that many motor neurons in each instead of one."""
    return [ncp_wiring(FEATURES, inter, command, bins or motor, *rest, seed=seed)
            for inter, command, motor, *rest in ARCHITECTURES[arch]["ncps"]]


def scaled_wirings(arch: str, scale: float, seed: int = DEFAULT_SEED, bins: int = 0) -> list[Wiring]:
    """`arch`'s wirings with `scale` times its inter and command neurons (at least the fanouts
    into them), the fanouts as the architecture's: the same circuit, more neurons per layer
    (`bins`: as default_wirings)."""
    out = []
    for inter, command, motor, s_fan, i_fan, rec, m_fan in ARCHITECTURES[arch]["ncps"]:
        inter, command = max(s_fan, round(inter * scale)), max(i_fan, m_fan, round(command * scale))
        out.append(ncp_wiring(FEATURES, inter, command, bins or motor, s_fan, i_fan, rec, m_fan, seed=seed))
    return out


def _trunk(layers, in_channels: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    c = in_channels
    for layer in layers:
        if layer[0] == "conv":
            _, filters, k, s = layer
            mods += [nn.Conv2d(c, filters, k, stride=s), nn.ReLU(inplace=True)]
            c = filters
        elif layer[0] == "pool":
            mods.append(nn.MaxPool2d(layer[1]))
        else:
            mods.append(nn.Dropout(layer[1]))
    return nn.Sequential(*mods)


def check_head(bins: int, readout: str) -> None:
    """ValueError unless `bins` is 0 (one steering output) or 2 or more, and `readout` one of READOUTS."""
    if bins == 1 or bins < 0 or readout not in READOUTS:
        raise ValueError(f"bins must be 0 (one steering output) or >= 2, readout one of {READOUTS}; "
                         f"got {bins}, {readout!r}")


def fit_mse(net: "DriveNet", out: torch.Tensor, labels: torch.Tensor, loss: torch.Tensor) -> float:
    """A training batch's mean squared steering error, for the logs: `loss` itself (net.loss),
    unless the head predicts bins (then its readout's error)."""
    if not net.bins:
        return loss.item()
    with torch.no_grad():
        return F.mse_loss(net.steering(out), labels).item()


class DriveNet(nn.Module):
    """PilotNet-style trunk, dense 100, then a dense head (cnn) or NCPs whose outputs are averaged;
    with `bins` > 0 the head predicts that many logits over steering bins (see the module's
    docstring), read out by `readout`."""

    def __init__(self, arch: str, input_hw=(66, 200), wirings: list[Wiring] | None = None,
                 ode_unfolds: int = 6, epsilon: float = 1e-8, bins: int = 0, readout: str = "mean") -> None:
        super().__init__()
        if arch not in ARCHITECTURES:
            raise ValueError(f"unknown architecture {arch!r}; choose from {', '.join(ARCHITECTURES)}")
        check_head(bins, readout)
        self.arch = arch
        self.input_hw = tuple(input_hw)
        self.bins, self.readout = bins, readout
        cfg = ARCHITECTURES[arch]
        wirings = default_wirings(arch, bins=bins) if wirings is None else wirings
        if len(wirings) != len(cfg["ncps"]):
            raise ValueError(f"{arch} takes {len(cfg['ncps'])} wirings, got {len(wirings)}")
        if any(w.motor_size != (bins or 1) for w in wirings):
            raise ValueError(f"each wiring needs {bins or 1} motor neurons (bins {bins})")
        # channels-last: frames arrive (H, W, C), so the permute below costs nothing, and
        # oneDNN's convolutions are faster in this layout on CPU
        self.trunk = _trunk(cfg["trunk"], 3).to(memory_format=torch.channels_last)
        with torch.no_grad():
            flat = self.trunk(torch.zeros(1, 3, *self.input_hw)).numel()
        self.features = nn.Linear(flat, FEATURES)
        if wirings:
            self.head = None
            self.ncps = nn.ModuleList(LtcCell(w, ode_unfolds, epsilon) for w in wirings)
        else:
            sizes = [FEATURES, *CNN_HEAD]
            layers: list[nn.Module] = []
            for a, b in zip(sizes, sizes[1:]):
                layers += [nn.Linear(a, b), nn.ReLU()]
            self.head = nn.Sequential(*layers, nn.Linear(sizes[-1], bins or 1))
            self.ncps = nn.ModuleList()
        self.register_buffer("centres", torch.linspace(-1.0, 1.0, bins) if bins else None, persistent=False)

    @property
    def wirings(self) -> list[Wiring]:
        return [cell.wiring for cell in self.ncps]

    def initial_state(self, batch: int = 1) -> State:
        return tuple(cell.initial_state(batch) for cell in self.ncps)

    def trunk_output(self, frames: torch.Tensor) -> torch.Tensor:
        """Frames (N, H, W, 3), 0..255 (float, or uint8 as the data loader gives them) -> the
        convolutions' output (N, flat), before the dense features layer."""
        # a float32 copy (a uint8 batch is converted here), normalised in place: one pass fewer
        x = frames.permute(0, 3, 1, 2).to(torch.float32, copy=True).div_(127.5).sub_(1.0)
        return self.trunk(x).flatten(1)

    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        """Frames (N, H, W, 3), 0..255 -> features (N, 100)."""
        return torch.relu(self.features(self.trunk_output(frames)))

    def forward(self, frames: torch.Tensor, state: State | None = None, dt=1.0):
        """Frames (B, T, H, W, 3) -> the head's output (steering (B, T), or logits (B, T, bins))
        and the state after the last frame."""
        batch, steps = frames.shape[:2]
        f = self.encode(frames.reshape(batch * steps, *frames.shape[2:])).reshape(batch, steps, -1)
        return self.decide(f, state, dt)

    def decide(self, features: torch.Tensor, state: State | None = None, dt=1.0):
        """Features (B, T, 100) -> the head's output (as forward) and the state after the last
        step: the head or NCPs."""
        # under autocast (bidil-train --precision bf16) only the CNN trunk runs in low precision:
        # the head and the LTC ODE stay in float32
        with torch.autocast(device_type=features.device.type, enabled=False):
            f = features.float()
            if self.head is not None:
                y = self.head(f)
                return (y if self.bins else y[..., 0]), ()
            ys, new_state = run_cells(list(self.ncps), f, list(state) if state else [None] * len(self.ncps), dt)
            y = torch.stack(ys).mean(0)
            return (y if self.bins else y[..., 0]), tuple(new_state)

    def steering(self, out: torch.Tensor) -> torch.Tensor:
        """The head's output (forward's) -> normalised steering, its shape less the bins axis."""
        if not self.bins:
            return out
        p = torch.softmax(out, dim=-1)
        if self.readout == "mode":  # the most likely bin and its neighbours
            near = (torch.arange(self.bins, device=out.device) - p.argmax(-1, keepdim=True)).abs() <= 1
            p = p * near
        return (p * self.centres).sum(-1) / p.sum(-1)

    def loss(self, out: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """The training loss of the head's output against normalised steering labels: the mean
        squared error, or with bins the cross-entropy to soft labels (a Gaussian of one bin's width)."""
        if not self.bins:
            return F.mse_loss(out, labels)
        width = 2.0 / (self.bins - 1)
        soft = torch.softmax(-0.5 * ((labels.unsqueeze(-1) - self.centres) / width) ** 2, dim=-1)
        return -(soft * torch.log_softmax(out, dim=-1)).sum(-1).mean()

    def step(self, frame: torch.Tensor, state: State | None = None, dt=1.0):
        """One frame (B, H, W, 3) -> steering (B,) and the new state."""
        dt = torch.as_tensor(dt, dtype=torch.float32).reshape(-1, 1)
        y, state = self.forward(frame.unsqueeze(1), state, dt)
        return self.steering(y[:, 0]), state

    @torch.no_grad()
    def apply_weight_constraints(self, min_tau: float = 0.0) -> None:
        """Keep every LTC's gleak, cm, w and sensory_w non-negative (after each optimiser step),
        and its leak time constants at least `min_tau` (models.ltc.LtcCell.apply_weight_constraints)."""
        for cell in self.ncps:
            cell.apply_weight_constraints(min_tau)
