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
import functools
import itertools
import math
from collections.abc import Callable, Mapping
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


@functools.lru_cache(maxsize=8)
def _multilinear(k: int) -> Callable[[list[float], list[float]], tuple[float, tuple[float, ...]]]:
    """``interp(c, f) -> (value, derivatives)`` of the ``k``-linear interpolant of the ``2^k``
    corner values ``c`` (the last axis fastest) at fractions ``f`` (the last axis first), with
    its derivative along each axis per unit fraction, in the order of ``f``.

    Straight-line float arithmetic, generated once per ``k``: a corner loop costs ~300 ns per
    list comprehension and numpy ~1 us per call on 32 numbers, against ~30 ns per float
    operation here. Each axis is reduced by ``lo + f (hi - lo)``; its derivative is the
    difference ``hi - lo`` reduced over the axes still left.
    """
    lines, count = [], itertools.count()

    def emit(expr: str) -> str:
        name = f"t{next(count)}"
        lines.append(f"{name} = {expr}")
        return name

    def reduce(names: list[str], fracs: list[str]) -> str:
        for f in fracs:
            names = [
                emit(f"{a} + {f} * ({b} - {a})")
                for a, b in zip(names[::2], names[1::2], strict=True)
            ]
        return names[0]

    names, fracs, derivs = [f"c{i}" for i in range(2**k)], [f"f{j}" for j in range(k)], []
    for j, f in enumerate(fracs):
        diff = [emit(f"{b} - {a}") for a, b in zip(names[::2], names[1::2], strict=True)]
        derivs.append(reduce(diff, fracs[j + 1 :]))
        names = [emit(f"{a} + {f} * {d}") for a, d in zip(names[::2], diff, strict=True)]
    body = "\n    ".join(
        [f"{', '.join(fracs)}, = f", f"{', '.join(f'c{i}' for i in range(2**k))}, = c", *lines]
    )
    src = f"def interp(c, f):\n    {body}\n    return {names[0]}, ({', '.join(derivs)},)\n"
    scope: dict[str, Any] = {}
    exec(compile(src, f"<multilinear {k}>", "exec"), scope)  # our own source, from the loop above
    return scope["interp"]


class _OneState:
    """Precomputed tables for :meth:`GridValue.evaluate_one` (a few us per call).

    The ``2^(n+1)`` corners of the cell in space and time come from one ``take`` on the flat
    table (their offsets precomputed per pattern of periodic axes that close the circle),
    and value, ``dV/dt`` and ``grad V`` from one pass of :func:`_multilinear` with time as
    the slowest axis: the batched path's ``(1 - wt) v_lo + wt v_hi`` and ``(v_hi - v_lo) /
    dt``, reduced in another order (the same numbers to rounding).
    """

    def __init__(self, gv: GridValue) -> None:
        n = gv.state_dim
        self.axes = gv.grid.axes
        vals = gv.values.detach()
        flat = vals.reshape(vals.shape[0], -1).cpu().numpy()  # a view, not a copy
        self.flat1, self.per_slice = flat.reshape(-1), flat.shape[1]
        self.times = gv.times.tolist()
        self.strides = gv._strides
        bits = np.array(gv._corners, dtype=bool)  # (2^n, n), the last axis fastest
        self.bits = bits
        self.offsets = bits.astype(np.int64) @ np.array(self.strides, dtype=np.int64)
        # offsets of both time slices' corners by (wrapping axes as a bit mask, k1 - k)
        periodic = [i for i, a in enumerate(self.axes) if a.periodic]
        self.wrap_bit = {i: 1 << j for j, i in enumerate(periodic)}
        self.corner_offsets: dict[tuple[int, int], np.ndarray] = {}
        for mask in range(1 << len(periodic)):
            spatial = self.offsets.copy()
            for i, bit in self.wrap_bit.items():
                if mask & bit:  # the cell that closes the circle: its upper node is node 0
                    spatial -= bits[:, i] * (self.axes[i].n * self.strides[i])
            for dk in (0, 1):
                both = np.concatenate([spatial, spatial + dk * self.per_slice])
                self.corner_offsets[mask, dk] = both
        self.interp = _multilinear(n + 1)
        # the same as arrays over the axes for values()
        axes = self.axes
        self.lo, self.hi = np.array([a.lo for a in axes]), np.array([a.hi for a in axes])
        self.periodic = np.array(periodic, dtype=np.int64)
        # the periodic columns for values(): a slice when adjacent (a view, not a fancy index)
        self.per_cols: slice | np.ndarray | None = None
        if periodic:
            adjacent = periodic == list(range(periodic[0], periodic[-1] + 1))
            self.per_cols = slice(periodic[0], periodic[-1] + 1) if adjacent else self.periodic
            self.per_lo, per_hi = self.lo[self.per_cols], self.hi[self.per_cols]
            self.per_period = per_hi - self.per_lo
            self.per_nodes = np.array([axes[i].n for i in periodic])
            self.per_last = self.per_nodes - 1
        self.wrap_bits = np.array([self.wrap_bit[i] for i in periodic], dtype=np.int64)
        self.stretched = np.array([a.stretch > 0 for a in axes])
        self.beta = np.array([a.stretch or 1.0 for a in axes])
        self.xi0 = np.array([a.xi0 for a in axes])
        self.scale = np.array([a.scale if a.stretch else 1.0 for a in axes])
        self.centre = np.array([a.centre if a.stretch else a.lo for a in axes])
        self.h = np.array([a.spacing for a in axes])
        self.nodes = np.array([a.n for a in axes])
        self.upper = np.array([a.n - 1 if a.periodic else a.n - 2 for a in axes])  # last k0
        self.stride_array = np.array(self.strides, dtype=np.int64)
        self.minus_plus, self.one_zero = np.array([-1.0, 1.0]), np.array([1.0, 0.0])
        # both[pick] of axis i: (K, 1, ..., 1, 2) with i unit axes, for w[..., None] * it
        self.outer_picks = [(slice(None), *([None] * i), i) for i in range(1, n)]
        self.offset_table = [
            np.stack([self.corner_offsets[mask, dk] for mask in range(1 << len(periodic))])
            for dk in (0, 1)
        ]
        # the same per axis for __call__ (cosh(asinh z) = sqrt(1 + z^2) gives the metric)
        self.axis_terms = [
            (
                self.wrap_bit.get(i, 0),
                a.lo,
                a.hi,
                a.n - 1,
                self.strides[i],
                a.spacing,
                a.stretch,
                a.xi0,
                a.scale if a.stretch else 1.0,
                a.centre,
            )
            for i, a in enumerate(self.axes)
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
        """The value of :meth:`__call__` at the rows of ``x`` ``(K, n)``, vectorised over the
        states and the axes at once: each numpy call costs ~0.5 us here whatever its size,
        so the count of calls is the cost (clip and fancy indexing cost several)."""
        lo, hi, per = self.lo, self.hi, self.per_cols
        if per is not None:
            x = x.copy()
            x[:, per] = (x[:, per] - self.per_lo) % self.per_period + self.per_lo
        xc = np.minimum(np.maximum(x, lo), hi)
        # a periodic coordinate, wrapped, lies inside: only bounded ones count
        beyond = x - xc
        z = (xc - self.centre) / self.scale  # (x - lo) on a uniform axis
        pos = np.where(self.stretched, self.xi0 + np.arcsinh(z) / self.beta, z) / self.h
        if per is not None:
            pos[:, per] %= self.per_nodes
        k0 = np.minimum(np.maximum(pos.astype(np.int64), 0), self.upper)
        frac = np.minimum(np.maximum(pos - k0, 0.0), 1.0)
        k, k1, wt, _ = self._bracket(t)
        if per is None:
            offsets = self.offset_table[k1 - k][:1]
        else:  # cells that close the circle
            offsets = self.offset_table[k1 - k][(k0[:, per] == self.per_last) @ self.wrap_bits]
        idx = offsets + (k0 @ self.stride_array + k * self.per_slice)[:, None]
        corners = self.flat1.take(idx).reshape(len(x), 2, -1)  # (K, 2 slices, 2^n)
        # the corner weights prod_i (1 - f_i or f_i), axis 0 first, by outer products (the
        # last axis fastest, as in self.bits); f * -1 + 1 is 1 - f exactly
        both = frac[..., None] * self.minus_plus + self.one_zero
        w = both[:, 0]
        for pick in self.outer_picks:
            w = w[..., None] * both[pick]
        value = (corners * w.reshape(len(x), 1, -1)).sum(-1) @ np.array((1.0 - wt, wt))
        if beyond.any():  # rarely: the states outside the grid
            outside = np.abs(beyond).max(-1)
            value = np.where(outside > 0, np.minimum(value, -outside), value)
        return value

    def __call__(self, x: np.ndarray, t: float) -> tuple[float, float, np.ndarray]:
        fracs: list[float] = []  # the last axis first, as _multilinear takes them
        dpos: list[float] = []  # d(node position)/dx per axis
        base = mask = 0
        outside = 0.0
        for xi, (wrap_bit, lo, hi, last, stride, h, beta, shift, scale, centre) in zip(
            x.tolist(), self.axis_terms, strict=True
        ):
            if wrap_bit:  # periodic, uniform; the remainder of pos is the batched path's
                pos = ((xi - lo) % (hi - lo)) / h % (last + 1)
                k0 = int(pos)
                if k0 >= last:  # the cell that closes the circle
                    k0 = last
                    mask |= wrap_bit
                dpos.append(1.0 / h)
            else:
                if xi < lo:
                    outside, xi = max(outside, lo - xi), lo
                elif xi > hi:
                    outside, xi = max(outside, xi - hi), hi
                if beta:  # stretched: node positions uniform in xi0 + asinh(z) / beta
                    z = (xi - centre) / scale
                    pos = (shift + math.asinh(z) / beta) / h
                    dpos.append(1.0 / (h * scale * beta * math.sqrt(1.0 + z * z)))
                else:
                    pos = (xi - lo) / h
                    dpos.append(1.0 / h)
                k0 = int(pos)
                if k0 >= last:
                    k0 = last - 1
                elif k0 < 0:
                    k0 = 0
            f = pos - k0
            fracs.insert(0, 0.0 if f < 0.0 else 1.0 if f > 1.0 else f)
            base += k0 * stride

        k, k1, wt, dt = self._bracket(t)
        offsets = self.corner_offsets[mask, k1 - k]
        corners = self.flat1.take(offsets + (base + k * self.per_slice)).tolist()
        fracs.append(wt)
        value, derivs = self.interp(corners, fracs)
        grad = np.array([d * s for d, s in zip(derivs[-2::-1], dpos, strict=True)])
        if outside > 0:
            value = min(value, -outside)
        return float(value), float(derivs[-1] / dt), grad
