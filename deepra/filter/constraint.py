"""The paper's constraint ``a . u >= b`` from ``V``, ``V_t``, ``grad V`` and the model's terms.

One set of functions for one state (numpy, shapes ``(n,)``) and for a batch (torch, a
leading ``B``): ``f = f0 + G u + D d`` gives ``a = grad V . G`` and ``b = -alpha(V) - V_t -
grad V . f0 - min_{d in D} (grad V . D) d``; over the box ``D = c_d +- r_d`` that minimum is
``s . c_d - |s| . r_d`` with ``s = grad V . D``.
"""

from __future__ import annotations

from types import ModuleType
from typing import TypeVar

import numpy as np
import torch
from torch import Tensor

A = TypeVar("A", np.ndarray, Tensor)


def namespace(x: np.ndarray | Tensor) -> ModuleType:
    """``torch`` for tensors, ``numpy`` otherwise: the functions below use what both have."""
    return torch if isinstance(x, Tensor) else np


def vecmat(p: A, M: A) -> A:
    """``p @ M`` row by row: ``(..., n)`` times ``(..., n, k)`` is ``(..., k)``."""
    return (p[..., None, :] @ M)[..., 0, :]


def disturbance_switch(p: A, D: A | None, additive: bool) -> A:
    """``s = grad V . D`` (``D`` unused when it is the identity, ``additive``)."""
    return p if additive else vecmat(p, D)


def worst_disturbance(s: A, cd: A, rd: A) -> A:
    """The corner of the disturbance box ``cd +- rd`` minimising ``s . d``."""
    return cd - rd * namespace(s).sign(s)


def constraint_terms(
    vt, p: A, f0: A, G: A, D: A | None, cd: A, rd: A, alpha_v, additive: bool
) -> tuple[A, A]:
    """``(a, b)`` of the paper's constraint (no extra margin) from ``V_t``, ``grad V``,
    ``alpha(V)`` and ``(f0, G, D)`` at the state(s)."""
    a = vecmat(p, G)  # kept when only V or V_t is not finite: the fallback still uses grad V
    s = disturbance_switch(p, D, additive)
    worst_d = s @ cd - abs(s) @ rd
    b = -alpha_v - vt - (p * f0).sum(-1) - worst_d
    return a, b


def margin_at(v, margin: float, band: float | None):
    """The constraint's extra slack at value(s) ``v``: constant, or faded out linearly from
    ``margin`` at ``V <= 0`` to none at ``V >= band``."""
    if band is None:
        return margin
    z = 1.0 - v / band
    if isinstance(z, Tensor):
        return margin * z.clamp(0, 1)
    return margin * min(max(z, 0.0), 1.0)
