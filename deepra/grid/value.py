"""``GridValue``: a solved grid as a function ``V(x, t)`` with its derivatives.

Interpolation is multilinear in space (in the computational coordinates of stretched axes)
and linear in time; ``grad_x V`` and ``dV/dt`` are the exact derivatives of that interpolant,
so value and derivatives are mutually consistent. Periodic axes wrap.

Outside the grid (a bounded coordinate beyond its end) the answer is conservative: the value
is ``min(V(clamped x), -dist)`` where ``dist > 0`` is how far the state lies outside (in the
units of the offending coordinate), so it is always negative ("unsafe") and never NaN; the
derivatives are those at the clamped state. For ``t < -horizon`` the frozen ``V(x, -horizon)``
is returned with ``dV/dt = 0``; for ``t > 0`` the value at ``t = 0`` with ``dV/dt = 0``.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from torch import Tensor

from deepra.grid.grid import Grid
from deepra.value import ValueEvaluation, ValueFunction


class GridValue(ValueFunction):
    def __init__(
        self,
        grid: Grid,
        times: Tensor,
        values: Tensor,
        problem: Any = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        times = torch.as_tensor(times, dtype=torch.float64).reshape(-1)
        if values.shape != (times.numel(), *grid.shape):
            raise ValueError(
                f"values of shape {tuple(values.shape)} do not match {times.numel()} times x grid {grid.shape}"
            )
        if times.numel() > 1 and not bool((torch.diff(times) > 0).all()):
            raise ValueError("GridValue times must be strictly increasing")
        self.grid = grid
        self.times = times
        self.values = values
        self.problem = problem
        self.metadata = dict(metadata or {})
        self.state_dim = grid.ndim
        self.horizon = float(-times[0]) if times.numel() else 0.0
        self._flat = {values.device: values.reshape(times.numel(), -1)}
        strides = [1] * grid.ndim
        for i in range(grid.ndim - 2, -1, -1):
            strides[i] = strides[i + 1] * grid.shape[i + 1]
        self._strides = strides
        self._corners = list(itertools.product((0, 1), repeat=grid.ndim))
        self._one: _OneState | None = None  # the single-state tables, built on first use

    def at_time(self, t: float) -> Tensor:
        """The value on the grid nodes at time ``t`` (linear in time between slices)."""
        k, w, _ = self._time_bracket(torch.tensor([float(t)], dtype=torch.float64))
        k, w = int(k), float(w)
        return (1 - w) * self.values[k] + w * self.values[min(k + 1, len(self.times) - 1)]

    def _time_bracket(self, t: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Lower slice index, weight on the upper slice, and the slice interval length."""
        ts = self.times.to(t.device)
        nt = ts.numel()
        if nt == 1:
            z = torch.zeros_like(t)
            return z.long(), z, torch.ones_like(t)
        tc = t.to(torch.float64).clamp(float(ts[0]), float(ts[-1]))
        k = torch.searchsorted(ts, tc, right=True).sub(1).clamp(0, nt - 2)
        dt = ts[k + 1] - ts[k]
        w = (tc - ts[k]) / dt
        # Outside [-T, 0] the value is frozen in time, so no time derivative.
        dt = torch.where((t < ts[0]) | (t > ts[-1]), torch.full_like(dt, torch.inf), dt)
        return k, w, dt

    def evaluate(self, x: Tensor, t: Tensor | float) -> ValueEvaluation:
        return self._interpolate(x, t, derivatives=True)

    def value(self, x: Tensor, t: Tensor | float) -> Tensor:
        """``V`` alone: the same interpolant without the gradient's work (a third of the
        cost on four axes), for callers that need no derivatives (labels, scores)."""
        return self._interpolate(x, t, derivatives=False).value

    def _interpolate(self, x: Tensor, t: Tensor | float, derivatives: bool) -> ValueEvaluation:
        x, t = self._check_inputs(x, t)
        batch = x.shape[:-1]
        xf = x.reshape(-1, self.state_dim).to(torch.float64)
        tf = t.reshape(-1).to(torch.float64)
        n = self.state_dim

        lo_idx, frac, dpos_dx = [], [], []
        outside = torch.zeros(xf.shape[0], dtype=torch.float64, device=xf.device)
        for i, a in enumerate(self.grid.axes):
            xi = xf[:, i]
            if a.periodic:
                period = a.hi - a.lo
                xi = torch.remainder(xi - a.lo, period) + a.lo
            else:
                outside = torch.maximum(outside, torch.maximum(a.lo - xi, xi - a.hi))
                xi = xi.clamp(a.lo, a.hi)
            pos = a.to_computational(xi) / a.spacing
            scale = 1.0 / a.spacing
            if a.stretch:
                scale = scale / a.metric(a.to_computational(xi))
            dpos_dx.append(
                torch.as_tensor(scale, dtype=torch.float64, device=xf.device).expand_as(pos)
            )
            if a.periodic:
                pos = torch.remainder(pos, a.n)
                k0 = pos.floor().clamp(0, a.n - 1)
            else:
                k0 = pos.floor().clamp(0, a.n - 2)
            frac.append((pos - k0).clamp(0, 1))
            lo_idx.append(k0.long())

        k, wt, tdt = self._time_bracket(tf)
        if xf.device not in self._flat:  # copy the table to a new device once, not per call
            self._flat[xf.device] = next(iter(self._flat.values())).to(xf.device)
        flat = self._flat[xf.device]
        nt, per_slice = flat.shape
        k1 = (k + 1).clamp(max=nt - 1)
        # flat indices and torch.take: 2-D advanced indexing is ~30x slower on CPU
        row_lo, row_hi = k * per_slice, k1 * per_slice
        val = torch.zeros_like(outside)
        val_hi = torch.zeros_like(outside)
        grad = torch.zeros(xf.shape[0], n, dtype=torch.float64, device=xf.device)
        for corner in self._corners:
            idx = torch.zeros_like(lo_idx[0])
            w = torch.ones_like(outside)
            for i, a in enumerate(self.grid.axes):
                j = lo_idx[i] + corner[i]
                if a.periodic:
                    j = torch.remainder(j, a.n)
                idx = idx + j * self._strides[i]
                w = w * (frac[i] if corner[i] else 1 - frac[i])
            v_lo = torch.take(flat, row_lo + idx).to(torch.float64)
            v_hi = torch.take(flat, row_hi + idx).to(torch.float64)
            val = val + w * v_lo
            val_hi = val_hi + w * v_hi
            if not derivatives:
                continue
            v_t = (1 - wt) * v_lo + wt * v_hi
            for i in range(n):
                # d(weight)/d(frac_i): the product over the other axes, with sign of the corner
                wi = torch.ones_like(outside)
                for j2 in range(n):
                    if j2 != i:
                        wi = wi * (frac[j2] if corner[j2] else 1 - frac[j2])
                grad[:, i] = grad[:, i] + (1.0 if corner[i] else -1.0) * wi * v_t
        value = (1 - wt) * val + wt * val_hi
        dvdt = (val_hi - val) / tdt
        for i in range(n if derivatives else 0):
            grad[:, i] = grad[:, i] * dpos_dx[i]
        value = torch.where(outside > 0, torch.minimum(value, -outside), value)
        out_dtype = x.dtype
        return ValueEvaluation(
            value=value.reshape(batch).to(out_dtype),
            dvdt=dvdt.reshape(batch).to(out_dtype),
            grad=grad.reshape(*batch, n).to(out_dtype),
        )

    def evaluate_one(self, x: np.ndarray, t: float) -> tuple[float, float, np.ndarray]:
        """One state on the CPU in numpy: the same interpolant as :meth:`evaluate`.

        No input checks beyond what the caller (the filter) has already done: ``x`` is a
        finite float64 array of shape ``(n,)`` and ``t`` a finite float.
        """
        if self._one is None:
            self._one = _OneState(self)
        return self._one(x, t)

    def values_at(self, x: np.ndarray, t: float) -> np.ndarray:
        """``V`` at ``K`` states (float64 ``(K, n)``) at one time: :meth:`evaluate_one`'s
        interpolant vectorised over the states, value only."""
        if self._one is None:
            self._one = _OneState(self)
        return self._one.values(x, t)

    def __repr__(self) -> str:
        return f"GridValue({self.grid.describe()}, {self.times.numel()} times over [{-self.horizon:g}, 0])"


def splice_end(value: GridValue, end: GridValue) -> GridValue:
    """``value`` with its slices over ``end``'s horizon replaced by ``end``'s (a solve of the
    same problem on the same grid over the last seconds, with denser slices)."""
    if value.grid.to_config() != end.grid.to_config():
        raise ValueError(
            f"cannot splice values on different grids: {value.grid.describe()} and "
            f"{end.grid.describe()}"
        )
    if end.horizon > value.horizon or float(end.times[-1]) != float(value.times[-1]):
        raise ValueError(
            f"the end value must cover [-h, 0] with h <= {value.horizon:g}; it covers "
            f"[{float(end.times[0]):g}, {float(end.times[-1]):g}]"
        )
    # times increase, so the kept slices are a prefix: a view, not a boolean-indexed copy
    n_keep = int((value.times < float(end.times[0]) - 1e-9).sum())
    values = torch.cat([value.values[:n_keep], end.values.to(value.values.dtype)])
    return GridValue(
        value.grid,
        torch.cat([value.times[:n_keep], end.times]),
        values,
        problem=value.problem,
        metadata=dict(value.metadata),
    )


class _OneState:
    """Precomputed tables for :meth:`GridValue.evaluate_one` (about 20 us per call).

    The 2^n corners of the cell are gathered with one fancy index per time slice, and value
    and gradient come from one small matrix product: row 0 of ``W`` holds the multilinear
    weights, row ``i + 1`` their derivative along axis ``i``.
    """

    def __init__(self, gv: GridValue) -> None:
        n = gv.state_dim
        self.axes = gv.grid.axes
        vals = gv.values.detach()
        self.flat = vals.reshape(vals.shape[0], -1).cpu().numpy()
        self.times = gv.times.tolist()
        self.strides = gv._strides
        bits = np.array(gv._corners, dtype=bool)  # (2^n, n)
        self.bits = bits
        self.offsets = bits.astype(np.int64) @ np.array(self.strides, dtype=np.int64)
        # W[c, r] = prod_i q[IDX[c, r, i]] with q = [1-f_0, f_0, ..., 1-f_{n-1}, f_{n-1}, -1, 1]:
        # row r = 0 takes (1-f_i or f_i) on every axis, row r = i + 1 swaps axis i's factor
        # for the derivative of the linear hat (-1 or +1). One gather and one product.
        idx = 2 * np.arange(n)[None, None, :] + bits[:, None, :].astype(np.int64)
        idx = np.repeat(idx, n + 1, axis=1)
        for i in range(n):
            idx[:, i + 1, i] = 2 * n + bits[:, i].astype(np.int64)
        self.weight_idx = idx
        self.params = [
            (
                a.periodic,
                a.lo,
                a.hi,
                a.n,
                a.spacing,
                a.stretch,
                a.xi0,
                a.scale if a.stretch else 1.0,
                a.centre,
            )
            for a in self.axes
        ]

    def _bracket(self, t: float) -> tuple[int, int, float, float]:
        """Lower and upper slice, the weight on the upper one and the slice interval (``inf``
        outside the solved times, where the value is frozen and ``dV/dt = 0``)."""
        ts = self.times
        nt = len(ts)
        if nt == 1:
            k, wt, dt = 0, 0.0, math.inf
        else:
            tc = min(max(t, ts[0]), ts[-1])
            k = min(max(bisect.bisect_right(ts, tc) - 1, 0), nt - 2)
            dt = ts[k + 1] - ts[k]
            wt = (tc - ts[k]) / dt
            if t < ts[0] or t > ts[-1]:
                dt = math.inf
        return k, min(k + 1, nt - 1), wt, dt

    def values(self, x: np.ndarray, t: float) -> np.ndarray:
        """The value of :meth:`__call__` at the rows of ``x`` ``(K, n)``, vectorised."""
        base = np.zeros(len(x), dtype=np.int64)
        wrap = np.zeros((len(x), len(self.offsets)), dtype=np.int64)
        outside = np.zeros(len(x))
        frac = np.empty(x.shape)
        for i, (periodic, lo, hi, na, h, beta, xi0, scale, centre) in enumerate(self.params):
            xi = x[:, i]
            if periodic:
                xi = (xi - lo) % (hi - lo) + lo
            else:
                outside = np.maximum(outside, np.maximum(lo - xi, xi - hi))
                xi = np.clip(xi, lo, hi)
            pos = (xi0 + np.arcsinh((xi - centre) / scale) / beta) / h if beta else (xi - lo) / h
            if periodic:
                pos = pos % na
                k0 = np.minimum(pos.astype(np.int64), na - 1)
                # the cell that closes the circle: its upper node is node 0
                closes = (k0 == na - 1)[:, None] & self.bits[None, :, i]
                wrap -= closes * (na * self.strides[i])
            else:
                k0 = np.clip(pos.astype(np.int64), 0, na - 2)
            frac[:, i] = np.clip(pos - k0, 0.0, 1.0)
            base += k0 * self.strides[i]
        idx = base[:, None] + self.offsets[None, :] + wrap
        w = np.where(self.bits[None], frac[:, None, :], 1.0 - frac[:, None, :]).prod(-1)
        k, k1, wt, _ = self._bracket(t)
        value = (1.0 - wt) * (self.flat[k][idx] * w).sum(-1) + wt * (self.flat[k1][idx] * w).sum(-1)
        return np.where(outside > 0, np.minimum(value, -outside), value)

    def __call__(self, x: np.ndarray, t: float) -> tuple[float, float, np.ndarray]:
        qs: list[float] = []  # built per call (no shared buffer), one array at the end
        dpos: list[float] = []
        base = 0
        wrap = None
        outside = 0.0
        for i, (xi, (periodic, lo, hi, na, h, beta, xi0, scale, centre)) in enumerate(
            zip(x.tolist(), self.params, strict=True)
        ):
            if periodic:
                xi = (xi - lo) % (hi - lo) + lo
            else:
                outside = max(outside, lo - xi, xi - hi)
                xi = min(max(xi, lo), hi)
            if beta:
                c = xi0 + math.asinh((xi - centre) / scale) / beta
                pos = c / h
                dpos.append(1.0 / (h * scale * beta * math.cosh(beta * (c - xi0))))
            else:
                pos = (xi - lo) / h
                dpos.append(1.0 / h)
            if periodic:
                pos %= na
                k0 = min(int(pos), na - 1)
                if k0 == na - 1:  # the cell that closes the circle: its upper node is node 0
                    wrap = (wrap or []) + [i]
            else:
                k0 = min(max(int(pos), 0), na - 2)
            f = min(max(pos - k0, 0.0), 1.0)
            qs += (1.0 - f, f)
            base += k0 * self.strides[i]
        idx = base + self.offsets
        if wrap:
            for i in wrap:
                idx = idx - self.bits[:, i] * (self.params[i][3] * self.strides[i])

        k, k1, wt, dt = self._bracket(t)
        corners = self.flat[np.array(((k,), (k1,))), idx]  # (2, 2^n): both time slices

        qs += (-1.0, 1.0)
        w = np.array(qs)[self.weight_idx].prod(axis=-1)  # (2^n, n + 1)
        res = corners @ w  # (2, n + 1): value and d/dpos_i at both slices
        r = np.array((1.0 - wt, wt)) @ res
        value = float(r[0])
        dvdt = (float(res[1, 0]) - float(res[0, 0])) / dt
        grad = r[1:] * np.array(dpos)
        if outside > 0:
            value = min(value, -outside)
        return float(value), float(dvdt), grad
