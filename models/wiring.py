"""NCP wiring as data: a sensory and a recurrent adjacency matrix with polarities.

A wiring is plain data (two integer matrices), so it can be printed, saved in a model file
and compared. `ncp_wiring` builds the same matrices as ``ncps.wirings.NCP`` for the same
arguments and seed, bit for bit: it makes the same random draws in the same order.

Neuron ids follow ncps: ``[0, motor)`` are motor neurons, then command, then inter neurons.
``adjacency[src, dest]`` and ``sensory_adjacency[src, dest]`` hold -1, 0 or +1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_SEED = 22222


@dataclass(frozen=True)
class Wiring:
    """A wired LTC network: ``adjacency`` (units, units) and ``sensory_adjacency`` (inputs, units)."""

    adjacency: np.ndarray
    sensory_adjacency: np.ndarray
    motor_size: int

    def __post_init__(self) -> None:
        units = self.adjacency.shape[0]
        if self.adjacency.shape != (units, units):
            raise ValueError(f"adjacency must be square, got {self.adjacency.shape}")
        if self.sensory_adjacency.ndim != 2 or self.sensory_adjacency.shape[1] != units:
            raise ValueError(
                f"sensory_adjacency must be (inputs, {units}), got {self.sensory_adjacency.shape}"
            )
        if not 0 < self.motor_size <= units:
            raise ValueError(f"motor_size {self.motor_size} not in 1..{units}")
        for m in (self.adjacency, self.sensory_adjacency):
            if not np.isin(m, (-1, 0, 1)).all():
                raise ValueError("adjacency entries must be -1, 0 or 1")

    @property
    def units(self) -> int:
        return self.adjacency.shape[0]

    @property
    def input_size(self) -> int:
        return self.sensory_adjacency.shape[0]

    def to_dict(self) -> dict:
        return {
            "adjacency": self.adjacency.tolist(),
            "sensory_adjacency": self.sensory_adjacency.tolist(),
            "motor_size": self.motor_size,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Wiring":
        return cls(
            adjacency=np.asarray(d["adjacency"], dtype=np.int32),
            sensory_adjacency=np.asarray(d["sensory_adjacency"], dtype=np.int32),
            motor_size=int(d["motor_size"]),
        )

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Wiring)
            and self.motor_size == other.motor_size
            and np.array_equal(self.adjacency, other.adjacency)
            and np.array_equal(self.sensory_adjacency, other.sensory_adjacency)
        )


def ncp_wiring(
    input_size: int,
    inter: int,
    command: int,
    motor: int,
    sensory_fanout: int,
    inter_fanout: int,
    recurrent_command_synapses: int,
    motor_fanin: int,
    seed: int = DEFAULT_SEED,
) -> Wiring:
    """Build a Neural Circuit Policy wiring exactly as ``ncps.wirings.NCP(...).build(input_size)``."""
    if motor_fanin > command:
        raise ValueError(f"motor fanin {motor_fanin} > {command} command neurons")
    if sensory_fanout > inter:
        raise ValueError(f"sensory fanout {sensory_fanout} > {inter} inter neurons")
    if inter_fanout > command:
        raise ValueError(f"inter fanout {inter_fanout} > {command} command neurons")

    rng = np.random.RandomState(seed)
    units = inter + command + motor
    adj = np.zeros((units, units), dtype=np.int32)
    sens = np.zeros((input_size, units), dtype=np.int32)
    motors = list(range(motor))
    commands = list(range(motor, motor + command))
    inters = list(range(motor + command, units))
    sensory = list(range(input_size))

    def fan_out(mat, sources, targets, fanout, fill_sources, fill_fanin):
        """Connect each source to `fanout` targets, then feed unreached targets from `fill_sources`."""
        unreached = list(targets)
        for src in sources:
            for dest in rng.choice(targets, size=fanout, replace=False):
                if dest in unreached:
                    unreached.remove(dest)
                mat[src, dest] = rng.choice([-1, 1])
        for dest in unreached:
            for src in rng.choice(fill_sources, size=fill_fanin, replace=False):
                mat[src, dest] = rng.choice([-1, 1])

    # sensory -> inter
    fill = int(np.clip(int(input_size * sensory_fanout / inter), 1, input_size))
    fan_out(sens, sensory, inters, sensory_fanout, sensory, fill)
    # inter -> command (ncps clips this fan-in by the command count, not the inter count)
    fill = int(np.clip(int(inter * inter_fanout / command), 1, command))
    fan_out(adj, inters, commands, inter_fanout, inters, fill)
    # recurrent command synapses
    for _ in range(recurrent_command_synapses):
        src = rng.choice(commands)
        dest = rng.choice(commands)
        adj[src, dest] = rng.choice([-1, 1])
    # command -> motor: each motor draws `motor_fanin` commands; unreached commands get motors
    unreached = list(commands)
    for dest in motors:
        for src in rng.choice(commands, size=motor_fanin, replace=False):
            if src in unreached:
                unreached.remove(src)
            adj[src, dest] = rng.choice([-1, 1])
    fanout = int(np.clip(int(motor * motor_fanin / command), 1, motor))
    for src in unreached:
        for dest in rng.choice(motors, size=fanout, replace=False):
            adj[src, dest] = rng.choice([-1, 1])

    return Wiring(adjacency=adj, sensory_adjacency=sens, motor_size=motor)
