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
    def apply_weight_constraints(self, min_tau: float = 0.0) -> None:
        """Clip gleak, cm, w and sensory_w at zero (call after each optimiser step). With
        `min_tau` > 0, also raise cm so that every neuron's leak time constant cm / gleak (how long
        it holds its potential while its synapses are quiet) is at least `min_tau`, in the model's
        time unit (seconds for a model that keeps its state)."""
        for name in NON_NEGATIVE:
            getattr(self, name).clamp_(min=0.0)
        if min_tau > 0:
            self.cm.copy_(torch.maximum(self.cm, min_tau * self.gleak))

    def _synapses(self, kind: str):
        """The wired synapses of one kind ("recurrent" or "sensory") as flat tensors.

        Returns src (E,), sigma (E,), -sigma*mu (E,) and m (E, 2N) with m[e, dest] = w*erev and
        m[e, N + dest] = w, so that ``s @ m`` yields numerator and denominator in one product.
        A synapse masked out by the wiring does not exist here, exactly as the mask zeroes it.
        Without autograd (serving) the result is cached until a parameter changes.
        """
        if torch.is_grad_enabled():
            return self._gather_synapses(kind)
        key = (kind, *(p._version for p in self.parameters()), *(p.data_ptr() for p in self.parameters()))
        cache = self.__dict__.setdefault("_synapse_cache", {})
        if cache.get(kind, (None,))[0] != key:
            cache[kind] = (key, self._gather_synapses(kind))
        return cache[kind][1]

    def _gather_synapses(self, kind: str):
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
        (y,), (h,) = run_cells([self], x, [h], dt)
        return y, h

    def _step_terms(self, x: torch.Tensor, dt: torch.Tensor):
        """The state-independent terms of every step: a, b, cm_t (B, T, N), all steps at once."""
        num_s, den_s = self._sensory(x)
        cm_t = self.cm / (dt.unsqueeze(-1) / self.ode_unfolds)
        a = self.gleak * self.vleak + num_s            # loop-invariant part of the numerator
        b = cm_t + self.gleak + den_s + self.epsilon   # loop-invariant part of the denominator
        return a, b, cm_t


def _merged_recurrent(cells):
    """Block-diagonal union of several cells' recurrent synapses: they share no neurons, so one
    solver over all of them computes exactly what each would alone, with a fraction of the ops."""
    parts = [c._synapses("recurrent") for c in cells]
    if len(cells) == 1:
        (_, sigma, neg_sigma_mu, m), onehot = parts[0], cells[0]._recurrent_onehot
        return sigma, neg_sigma_mu, m, onehot
    key = tuple(id(p) for p in parts)
    cache = cells[0].__dict__.setdefault("_merged_cache", {})
    if not torch.is_grad_enabled() and key in cache:
        return cache[key][1]
    sizes = [c.state_size for c in cells]
    m = torch.cat((torch.block_diag(*[p[3][:, :n] for p, n in zip(parts, sizes)]),
                   torch.block_diag(*[p[3][:, n:] for p, n in zip(parts, sizes)])), dim=1)
    merged = (torch.cat([p[1] for p in parts]), torch.cat([p[2] for p in parts]), m,
              torch.block_diag(*[c._recurrent_onehot for c in cells]))
    if not torch.is_grad_enabled():
        cache.clear()
        cache[key] = (parts, merged)  # parts kept alive so their ids stay unique
    return merged


def run_cells(cells: list[LtcCell], x: torch.Tensor, states: list, dt=1.0):
    """Run several cells that read the same input sequence x (B, T, inputs) in one solver.

    states: one (B, units) tensor or None per cell; dt scalar, (B, 1) or (B, T), in the model's
    time unit. Returns ([y (B, T, motor)] per cell, [h_T (B, units)] per cell).
    """
    batch, steps = x.shape[:2]
    unfolds = {c.ode_unfolds for c in cells}
    if len(unfolds) != 1:
        raise ValueError("cells solved together must share ode_unfolds")
    dt = torch.as_tensor(dt, dtype=x.dtype, device=x.device)
    dt = (dt.reshape(-1, 1) if dt.dim() < 2 else dt).expand(batch, steps)
    terms = [c._step_terms(x, dt) for c in cells]
    a, b, cm_t = (torch.cat(t, dim=-1) for t in zip(*terms))
    h = torch.cat([c.initial_state(batch, x.device) if s is None else s for c, s in zip(cells, states)], dim=1)
    sigma, neg_sigma_mu, m, onehot = _merged_recurrent(cells)
    args = (h, a, b, cm_t, sigma, neg_sigma_mu, m, onehot, unfolds.pop())
    v = _UnfoldedOde.apply(*args) if torch.is_grad_enabled() else unfolded_ode(*args)[0]
    ys, hs = [], []
    for c, part in zip(cells, v.split([c.state_size for c in cells], dim=-1)):
        ys.append(c._readout(part))
        hs.append(part[:, -1])
    return ys, hs


def unfolded_ode(v, a, b, cm_t, sigma, neg_sigma_mu, m, onehot, unfolds: int, keep: bool = False):
    """The recurrent solver's forward pass: every step's state (B, T, N).

    With ``keep`` it also returns what the backward pass needs (the state before each unfold,
    the synapse activations and the denominators); without it (serving) it saves nothing.
    """
    n = v.shape[1]
    pick = onehot * sigma
    m_num, m_den = m[:, :n], m[:, n:]
    vs, ss, qs, states = [v], [], [], []
    for t in range(a.shape[1]):
        a_t, b_t, c_t = a[:, t], b[:, t], cm_t[:, t]
        for _ in range(unfolds):
            s = torch.sigmoid(torch.addmm(neg_sigma_mu, v, pick))
            q = torch.addmm(b_t, s, m_den)
            v = torch.addmm(torch.addcmul(a_t, c_t, v), s, m_num) / q
            if keep:
                vs.append(v)
                ss.append(s)
                qs.append(q)
        states.append(v)
    saved = (torch.stack(vs), torch.stack(ss), torch.stack(qs)) if keep else ()
    return torch.stack(states, dim=1), saved


class _UnfoldedOde(torch.autograd.Function):
    """The recurrent part of the solver over a whole sequence, with a hand-written backward.

    Per step t and unfold k:  s = sigmoid(v @ (onehot * sigma) - sigma*mu);  [num, den] = s @ m;
    v <- (a_t + cm_t * v + num) / (b_t + den), where onehot (N, E) picks each synapse's source.
    Autograd through ~10 tiny ops per unfold costs more than the arithmetic; this keeps the
    same math, evaluates each op once without graph bookkeeping, and returns every step's state.
    """

    @staticmethod
    def forward(ctx, v, a, b, cm_t, sigma, neg_sigma_mu, m, onehot, unfolds):
        states, saved = unfolded_ode(v, a, b, cm_t, sigma, neg_sigma_mu, m, onehot, unfolds,
                                     keep=any(ctx.needs_input_grad))
        if saved:
            ctx.unfolds = unfolds
            ctx.save_for_backward(*saved, cm_t, m, onehot, onehot * sigma)
        return states

    @staticmethod
    def backward(ctx, g_states):
        # v' = p / q with p = a + c*v + s @ m_num and q = b + s @ m_den, s = sigmoid(z):
        #   dp = g / q,  dq = -dp * v',  da = dp,  dc = dp * v,  db = dq,
        #   ds = [dp, dq] @ m^T,  dz = ds * s * (1 - s),  dv = dp * c + dz @ (onehot * sigma)^T.
        # Only what the next unfold needs is computed in the loop; everything that is a sum over
        # unfolds (da, db, dc, dm, dsigma) is done afterwards in a few large operations.
        vs, ss, qs, cm_t, m, onehot, pick = ctx.saved_tensors
        unfolds = ctx.unfolds
        batch, steps, n = g_states.shape
        # gpq[i] = [dp, dq'] with dq' = dp * v' = -dq; signs are restored after the loop
        gpq = torch.empty(steps * unfolds, batch, 2 * n, dtype=g_states.dtype, device=g_states.device)
        gzs = torch.empty_like(ss)
        m_signed_t = torch.cat((m[:, :n], -m[:, n:]), dim=1).t().contiguous()
        pick_t = pick.t().contiguous()
        gv = torch.zeros_like(g_states[:, 0])
        for t in reversed(range(steps)):
            gv = gv + g_states[:, t]
            c_t = cm_t[:, t]
            for k in reversed(range(unfolds)):
                i = t * unfolds + k
                gp, gq = gpq[i, :, :n], gpq[i, :, n:]
                torch.div(gv, qs[i], out=gp)
                torch.mul(gp, vs[i + 1], out=gq)
                torch.ops.aten.sigmoid_backward.grad_input(gpq[i] @ m_signed_t, ss[i], grad_input=gzs[i])
                gv = torch.addmm(gp * c_t, gzs[i], pick_t)
        per_step = (steps, unfolds, batch, n)
        gp_all, gq_all = gpq[..., :n], gpq[..., n:]
        ga = gp_all.reshape(per_step).sum(1).transpose(0, 1)
        gb = -gq_all.reshape(per_step).sum(1).transpose(0, 1)
        gc = (gp_all * vs[:-1]).reshape(per_step).sum(1).transpose(0, 1)
        e = onehot.shape[1]
        flat_s = ss.reshape(-1, e).t()
        gm = torch.cat((flat_s @ gp_all.reshape(-1, n), -(flat_s @ gq_all.reshape(-1, n))), dim=1)
        gsigma = (gzs * (vs[:-1] @ onehot)).sum((0, 1))
        gnsm = gzs.sum((0, 1))
        return gv, ga, gb, gc, gsigma, gnsm, gm, None, None
