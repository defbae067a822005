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

import itertools
from collections.abc import Mapping
from typing import Any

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
        nt = flat.shape[0]
        k1 = (k + 1).clamp(max=nt - 1)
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
            v_lo = flat[k, idx].to(torch.float64)
            v_hi = flat[k1, idx].to(torch.float64)
            v_t = (1 - wt) * v_lo + wt * v_hi
            val = val + w * v_lo
            val_hi = val_hi + w * v_hi
            for i in range(n):
                # d(weight)/d(frac_i): the product over the other axes, with sign of the corner
                wi = torch.ones_like(outside)
                for j2 in range(n):
                    if j2 != i:
                        wi = wi * (frac[j2] if corner[j2] else 1 - frac[j2])
                grad[:, i] = grad[:, i] + (1.0 if corner[i] else -1.0) * wi * v_t
        value = (1 - wt) * val + wt * val_hi
        dvdt = (val_hi - val) / tdt
        for i in range(n):
            grad[:, i] = grad[:, i] * dpos_dx[i]
        value = torch.where(outside > 0, torch.minimum(value, -outside), value)
        out_dtype = x.dtype
        return ValueEvaluation(
            value=value.reshape(batch).to(out_dtype),
            dvdt=dvdt.reshape(batch).to(out_dtype),
            grad=grad.reshape(*batch, n).to(out_dtype),
        )

    def __repr__(self) -> str:
        return f"GridValue({self.grid.describe()}, {self.times.numel()} times over [{-self.horizon:g}, 0])"
