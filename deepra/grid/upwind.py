"""Upwind first-derivative approximations along one axis of an n-D array.

Each scheme takes the array ``v`` and returns ``(left, right)``: the one-sided derivative
approximations ``D^- v`` and ``D^+ v`` at every node, in units of the axis spacing ``h``.
Ghost cells come from :func:`pad`: periodic wrap, or hj_reachability's
"extrapolate away from zero" (linear extrapolation whose slope never brings the ghost values
closer to zero, so a boundary cannot create a spurious zero level set).

Formulas: first order; ENO2 (choice by the smaller undivided second difference); WENO3 and
WENO5 of Jiang and Peng (Osher and Fedkiw, ch. 3) with the absolute ``eps = 1e-6`` that
hj_reachability uses.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

WENO_EPS = 1e-6

Scheme = Callable[[Tensor, int, float, bool], tuple[Tensor, Tensor]]


def pad(v: Tensor, dim: int, width: int, periodic: bool) -> Tensor:
    """Add ``width`` ghost cells on each side of ``dim``."""
    n = v.shape[dim]
    if periodic:
        return torch.cat([v.narrow(dim, n - width, width), v, v.narrow(dim, 0, width)], dim)
    shape = [1] * v.ndim
    shape[dim] = width
    k = torch.arange(1, width + 1, dtype=v.dtype, device=v.device).reshape(shape)
    first, second = v.narrow(dim, 0, 1), v.narrow(dim, 1, 1)
    last, before = v.narrow(dim, n - 1, 1), v.narrow(dim, n - 2, 1)
    left = first + torch.sign(first) * (second - first).abs() * k.flip(dim)
    right = last + torch.sign(last) * (last - before).abs() * k
    return torch.cat([left, v, right], dim)


def _forward_differences(v: Tensor, dim: int, h: float, periodic: bool, width: int):
    n = v.shape[dim]
    p = pad(v, dim, width, periodic)
    q = (p.narrow(dim, 1, n + 2 * width - 1) - p.narrow(dim, 0, n + 2 * width - 1)) * (1.0 / h)

    def Q(o: int) -> Tensor:  # (v[j+o+1] - v[j+o]) / h at every node j
        return q.narrow(dim, width + o, n)

    return Q


def first_order(v: Tensor, dim: int, h: float, periodic: bool) -> tuple[Tensor, Tensor]:
    Q = _forward_differences(v, dim, h, periodic, 1)
    return Q(-1), Q(0)


def eno2(v: Tensor, dim: int, h: float, periodic: bool) -> tuple[Tensor, Tensor]:
    Q = _forward_differences(v, dim, h, periodic, 2)
    qm2, qm1, q0, q1 = Q(-2), Q(-1), Q(0), Q(1)
    centred = (qm1 + q0) / 2
    left = torch.where((q0 - qm1).abs() < (qm1 - qm2).abs(), centred, (3 * qm1 - qm2) / 2)
    right = torch.where((q1 - q0).abs() < (q0 - qm1).abs(), (3 * q0 - q1) / 2, centred)
    return left, right


def _weno3_side(a: Tensor, b: Tensor, c: Tensor) -> Tensor:
    """Upwind-biased WENO3 from differences ``a, b, c`` ordered away from the upwind side."""
    w1 = (1 / 3) / (WENO_EPS + (b - a) ** 2) ** 2
    w2 = (2 / 3) / (WENO_EPS + (c - b) ** 2) ** 2
    return (w1 * (3 * b - a) / 2 + w2 * (b + c) / 2) / (w1 + w2)


def weno3(v: Tensor, dim: int, h: float, periodic: bool) -> tuple[Tensor, Tensor]:
    Q = _forward_differences(v, dim, h, periodic, 2)
    qm2, qm1, q0, q1 = Q(-2), Q(-1), Q(0), Q(1)
    return _weno3_side(qm2, qm1, q0), _weno3_side(q1, q0, qm1)


def _weno5_side(v1: Tensor, v2: Tensor, v3: Tensor, v4: Tensor, v5: Tensor) -> Tensor:
    s1 = (13 / 12) * (v1 - 2 * v2 + v3) ** 2 + 0.25 * (v1 - 4 * v2 + 3 * v3) ** 2
    s2 = (13 / 12) * (v2 - 2 * v3 + v4) ** 2 + 0.25 * (v2 - v4) ** 2
    s3 = (13 / 12) * (v3 - 2 * v4 + v5) ** 2 + 0.25 * (3 * v3 - 4 * v4 + v5) ** 2
    # Plain c_k / (s_k + eps)^2 weights: they cannot overflow float32 at steep kinks, and
    # compiled they are as fast as any one-division rewrite measured (benchmarks/).
    a1 = 0.1 / (s1 + WENO_EPS) ** 2
    a2 = 0.6 / (s2 + WENO_EPS) ** 2
    a3 = 0.3 / (s3 + WENO_EPS) ** 2
    p1 = v1 * (1 / 3) - v2 * (7 / 6) + v3 * (11 / 6)
    p2 = v2 * (-1 / 6) + v3 * (5 / 6) + v4 * (1 / 3)
    p3 = v3 * (1 / 3) + v4 * (5 / 6) - v5 * (1 / 6)
    return (a1 * p1 + a2 * p2 + a3 * p3) / (a1 + a2 + a3)


def weno5(v: Tensor, dim: int, h: float, periodic: bool) -> tuple[Tensor, Tensor]:
    Q = _forward_differences(v, dim, h, periodic, 3)
    qs = [Q(o) for o in range(-3, 3)]  # q_{j-3} .. q_{j+2}
    left = _weno5_side(*qs[0:5])
    right = _weno5_side(*qs[5:0:-1])
    return left, right


SCHEMES: dict[str, Scheme] = {"upwind1": first_order, "eno2": eno2, "weno3": weno3, "weno5": weno5}
