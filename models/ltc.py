"""The Liquid Time-Constant cell: the ncps ODE solver, stateful, with a per-sample elapsed time.

Math (ncps ``LTCCell``, semi-implicit Euler, ``ode_unfolds`` sub-steps per call):

    x' = x * input_w + input_b
    s_ij = sigmoid(sigma_ij * (v_i - mu_ij))        for synapse i -> j (recurrent or sensory)
    v <- (cm/(dt/unfolds) * v + gleak*vleak + sum_i w_ij s_ij erev_ij)
         / (cm/(dt/unfolds) + gleak + sum_i w_ij s_ij + epsilon)
    y  = v[:, :motor] * output_w + output_b

Parameter names, shapes and initial ranges are those of ncps, so state dicts map one to one.
The speed comes from sparsity: only the wired synapses are evaluated (about 3% of the dense
sensory matrix), the sensory side, which does not depend on the state, is evaluated for a whole
sequence at once, and numerator and denominator come from one matrix product.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from models.wiring import Wiring

INIT_RANGES = {
    "gleak": (0.001, 1.0),
    "vleak": (-0.2, 0.2),
    "cm": (0.4, 0.6),
    "w": (0.001, 1.0),
    "sigma": (3.0, 8.0),
    "mu": (0.3, 0.8),
    "sensory_w": (0.001, 1.0),
    "sensory_sigma": (3.0, 8.0),
    "sensory_mu": (0.3, 0.8),
}
NON_NEGATIVE = ("gleak", "cm", "w", "sensory_w")


class LtcCell(nn.Module):
    """A wired LTC cell. State (batch, units) in, state out; starts from zeros.

    Elapsed time ``dt`` is per sample, in the model's time unit (1.0 per frame for the authors'
    models, seconds for models trained here in sequence mode).
    """

    def __init__(self, wiring: Wiring, ode_unfolds: int = 6, epsilon: float = 1e-8) -> None:
        super().__init__()
        self.wiring = wiring
        self.ode_unfolds = ode_unfolds
        self.epsilon = epsilon
        n, s = wiring.units, wiring.input_size
        shapes = {
            "gleak": (n,), "vleak": (n,), "cm": (n,),
            "sigma": (n, n), "mu": (n, n), "w": (n, n),
            "sensory_sigma": (s, n), "sensory_mu": (s, n), "sensory_w": (s, n),
        }
        for name, shape in shapes.items():
            lo, hi = INIT_RANGES[name]
            self.register_parameter(name, nn.Parameter(torch.rand(*shape) * (hi - lo) + lo))
        self.erev = nn.Parameter(torch.tensor(wiring.adjacency, dtype=torch.float32))
        self.sensory_erev = nn.Parameter(torch.tensor(wiring.sensory_adjacency, dtype=torch.float32))
        self.register_buffer("sparsity_mask", torch.tensor(np.abs(wiring.adjacency), dtype=torch.float32))
        self.register_buffer(
            "sensory_sparsity_mask", torch.tensor(np.abs(wiring.sensory_adjacency), dtype=torch.float32)
        )
        self.input_w = nn.Parameter(torch.ones(s))
        self.input_b = nn.Parameter(torch.zeros(s))
        self.output_w = nn.Parameter(torch.ones(wiring.motor_size))
        self.output_b = nn.Parameter(torch.zeros(wiring.motor_size))
        # (src, dest) index lists of the wired synapses; not saved, they follow from the wiring
        for name, adj in (("recurrent", wiring.adjacency), ("sensory", wiring.sensory_adjacency)):
            src, dst = np.nonzero(adj)
            self.register_buffer(f"_{name}_src", torch.tensor(src, dtype=torch.long), persistent=False)
            self.register_buffer(f"_{name}_dst", torch.tensor(dst, dtype=torch.long), persistent=False)
        onehot = torch.zeros(wiring.units, len(self._recurrent_src))
        onehot[self._recurrent_src, torch.arange(len(self._recurrent_src))] = 1.0
        self.register_buffer("_recurrent_onehot", onehot, persistent=False)

    @property
    def state_size(self) -> int:
        return self.wiring.units

    @property
    def motor_size(self) -> int:
        return self.wiring.motor_size

    def initial_state(self, batch: int, device: torch.device | None = None) -> torch.Tensor:
        """The zero state (batch, units)."""
        return torch.zeros(batch, self.state_size, device=device or self.gleak.device)

    @torch.no_grad()
    def apply_weight_constraints(self) -> None:
        """Clip gleak, cm, w and sensory_w at zero (call after each optimiser step)."""
        for name in NON_NEGATIVE:
            getattr(self, name).clamp_(min=0.0)

    def _synapses(self, kind: str):
        """The wired synapses of one kind ("recurrent" or "sensory") as flat tensors.

        Returns src (E,), sigma (E,), -sigma*mu (E,) and m (E, 2N) with m[e, dest] = w*erev and
        m[e, N + dest] = w, so that ``s @ m`` yields numerator and denominator in one product.
        A synapse masked out by the wiring does not exist here, exactly as the mask zeroes it.
        """
        prefix = "" if kind == "recurrent" else "sensory_"
        src, dst = getattr(self, f"_{kind}_src"), getattr(self, f"_{kind}_dst")
        sigma = getattr(self, prefix + "sigma")[src, dst]
        mu = getattr(self, prefix + "mu")[src, dst]
        w = getattr(self, prefix + "w")[src, dst]
        erev = getattr(self, prefix + "erev")[src, dst]
        n = self.state_size
        rows = torch.arange(src.numel(), device=w.device)
        m = torch.zeros(src.numel(), 2 * n, dtype=w.dtype, device=w.device)
        m = m.index_put((rows, dst), w * erev).index_put((rows, dst + n), w)
        return src, sigma, -sigma * mu, m

    def _sensory(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Sensory numerator and denominator for inputs x (..., inputs) -> two (..., units)."""
        x = x * self.input_w + self.input_b
        src, sigma, neg_sigma_mu, m = self._synapses("sensory")
        nd = torch.sigmoid(torch.addcmul(neg_sigma_mu, x.index_select(-1, src), sigma)) @ m
        return nd[..., : self.state_size], nd[..., self.state_size :]

    def _readout(self, v: torch.Tensor) -> torch.Tensor:
        return v[..., : self.motor_size] * self.output_w + self.output_b

    def forward(self, x: torch.Tensor, h: torch.Tensor | None = None, dt=1.0):
        """One step: x (B, inputs), h (B, units) or None, dt scalar or (B,) -> (y (B, motor), h)."""
        y, h = self.sequence(x.unsqueeze(1), h, torch.as_tensor(dt).reshape(-1, 1))
        return y[:, 0], h

    def sequence(self, x: torch.Tensor, h: torch.Tensor | None = None, dt=1.0):
        """A sequence: x (B, T, inputs), dt scalar, (B, 1) or (B, T) -> (y (B, T, motor), h_T)."""
        batch, steps = x.shape[:2]
        if h is None:
            h = self.initial_state(batch, x.device)
        dt = torch.as_tensor(dt, dtype=x.dtype, device=x.device)
        dt = (dt.reshape(-1, 1) if dt.dim() < 2 else dt).expand(batch, steps)
        num_s, den_s = self._sensory(x)  # every step at once: the sensory side has no state
        cm_t = self.cm / (dt.unsqueeze(-1) / self.ode_unfolds)    # (B, T, N)
        a = self.gleak * self.vleak + num_s                       # loop-invariant numerator part
        b = cm_t + self.gleak + den_s + self.epsilon              # loop-invariant denominator part
        src, sigma, neg_sigma_mu, m = self._synapses("recurrent")
        states = _UnfoldedOde.apply(h, a, b, cm_t, sigma, neg_sigma_mu, m, self._recurrent_onehot, self.ode_unfolds)
        return self._readout(states), states[:, -1]


class _UnfoldedOde(torch.autograd.Function):
    """The recurrent part of the solver over a whole sequence, with a hand-written backward.

    Per step t and unfold k:  s = sigmoid(v @ (onehot * sigma) - sigma*mu);  [num, den] = s @ m;
    v <- (a_t + cm_t * v + num) / (b_t + den), where onehot (N, E) picks each synapse's source.
    Autograd through ~10 tiny ops per unfold costs more than the arithmetic; this keeps the
    same math, evaluates each op once without graph bookkeeping, and returns every step's state.
    """

    @staticmethod
    def forward(ctx, v, a, b, cm_t, sigma, neg_sigma_mu, m, onehot, unfolds):
        n = v.shape[1]
        steps = a.shape[1]
        pick = onehot * sigma
        vs, ss, qs = [v], [], []
        states = []
        for t in range(steps):
            a_t, b_t, c_t = a[:, t], b[:, t], cm_t[:, t]
            for _ in range(unfolds):
                s = torch.sigmoid(torch.addmm(neg_sigma_mu, v, pick))
                nd = s @ m
                q = b_t + nd[:, n:]
                v = (torch.addcmul(a_t, c_t, v) + nd[:, :n]) / q
                vs.append(v)
                ss.append(s)
                qs.append(q)
            states.append(v)
        ctx.unfolds = unfolds
        ctx.save_for_backward(torch.stack(vs), torch.stack(ss), torch.stack(qs), cm_t, m, onehot, pick)
        return torch.stack(states, dim=1)

    @staticmethod
    def backward(ctx, g_states):
        vs, ss, qs, cm_t, m, onehot, pick = ctx.saved_tensors
        unfolds = ctx.unfolds
        batch, steps, n = g_states.shape
        ga = torch.empty_like(g_states)
        gb = torch.empty_like(g_states)
        gc = torch.empty_like(g_states)
        gnds = torch.empty(steps * unfolds, batch, 2 * n, dtype=g_states.dtype, device=g_states.device)
        gzs = torch.empty_like(ss)
        m_t = m.t().contiguous()
        pick_t = pick.t().contiguous()
        gv = torch.zeros_like(g_states[:, 0])
        for t in reversed(range(steps)):
            gv = gv + g_states[:, t]
            c_t = cm_t[:, t]
            ga_t = torch.zeros_like(gv)
            gb_t = torch.zeros_like(gv)
            gc_t = torch.zeros_like(gv)
            for k in reversed(range(unfolds)):
                i = t * unfolds + k
                gp = gv / qs[i]
                gq = -gp * vs[i + 1]
                ga_t += gp
                gb_t += gq
                gc_t.addcmul_(gp, vs[i])
                gnd = torch.cat((gp, gq), dim=1)
                gnds[i] = gnd
                s = ss[i]
                gz = (gnd @ m_t) * s * (1 - s)
                gzs[i] = gz
                gv = torch.addmm(gp * c_t, gz, pick_t)
            ga[:, t], gb[:, t], gc[:, t] = ga_t, gb_t, gc_t
        e = onehot.shape[1]
        gm = ss.reshape(-1, e).t() @ gnds.reshape(-1, 2 * n)
        gsigma = (gzs * (vs[:-1] @ onehot)).sum((0, 1))
        gnsm = gzs.sum((0, 1))
        return gv, ga, gb, gc, gsigma, gnsm, gm, None, None
