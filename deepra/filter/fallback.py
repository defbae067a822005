"""What the filter does when the QP has no answer (or its action fails the lookahead).

Without ``fallback_candidates``: the HJ optimal control ``argmax_u grad V . G u`` (bang-bang;
the disturbance term does not depend on ``u``). With ``N`` of them: the discrete-time choice
over ``N`` actions spread over the box (one input) or on the segment from the clipped
``u_nom`` to the optimal control: the one closest to ``u_nom`` whose RK4 step passes the
one-step condition, else the one with the largest ``V(x')``. The same choice on the per-step
path (numpy, :func:`discrete_best_one`) and in :meth:`SafetyFilter.filter_batch` (torch,
:func:`discrete_best`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from deepra.filter.constraint import A, namespace
from deepra.filter.onestep import (
    OneState,
    OneStepCheck,
    best_value,
    segment,
    take_rows,
    weights,
)
from deepra.filter.qp import box_argmax


def optimal_control(a: A, lo: A, hi: A) -> A:
    """Per row, the box vertex maximising ``a . u``; the box centre where ``a`` is not finite."""
    if a.ndim == 1 and isinstance(a, np.ndarray):  # one state (the per-step call): no masks
        finite = math.isfinite(float(a.sum())) or bool(np.isfinite(a).all())
        return box_argmax(a, lo, hi) if finite else (lo + hi) / 2
    xp = namespace(a)
    finite = xp.isfinite(a).all(-1)[..., None]
    return xp.where(finite, box_argmax(a, lo, hi), (lo + hi) / 2)


def candidates(u_nom: A, u_opt: A, lo: A, hi: A, n: int) -> A:
    """``(B, n, m)`` actions for the discrete-time fallback (``u_nom``, ``u_opt``: ``(B, m)``):
    evenly over the box for one control, else on the segment from the clipped ``u_nom`` to
    ``u_opt``."""
    xp, w = namespace(u_nom), weights(n, u_nom)
    if u_nom.shape[-1] == 1:
        return xp.broadcast_to(segment(lo, hi, w), (*u_nom.shape[:-1], n, 1))
    return segment(xp.minimum(xp.maximum(u_nom, lo), hi), u_opt, w)


def discrete_best(
    check: OneStepCheck, x: A, tau: A, p: A, u_nom: A, u_opt: A, need: A, lo: A, hi: A, n: int
) -> tuple[A, A]:
    """Per row, of the :func:`candidates`, the one closest to ``u_nom`` (max-norm) whose step
    reaches ``need``, else the one with the largest ``V(x')``; and whether one reached it."""
    xp = namespace(x)
    cand = candidates(u_nom, u_opt, lo, hi, n)
    v1 = check.next_values(x, tau, p, cand)
    ok = v1 >= need[:, None]  # NaN fails
    passed = ok.any(-1)
    dist = xp.where(ok, xp.amax(abs(cand - u_nom[:, None, :]), -1), math.inf)
    pick = dist.argmin(-1)
    if not bool(passed.all()):  # rows where none passes take the largest V(x')
        pick = xp.where(passed, pick, best_value(v1))
    return take_rows(cand, pick), passed


def discrete_best_one(
    one: OneState,
    u_nom: np.ndarray,
    u_opt: np.ndarray,
    need: float,
    lo: np.ndarray,
    hi: np.ndarray,
    n: int,
) -> tuple[np.ndarray, bool]:
    """:func:`discrete_best` at one state (the per-step call; ``u_nom``, ``u_opt``: ``(m,)``)."""
    if u_nom.shape[0] == 1:  # the same points every call: built once (~7 us a call)
        cand = _box_points(float(lo[0]), float(hi[0]), n)
    else:
        cand = candidates(u_nom[None], u_opt[None], lo, hi, n)[0]
    v1 = one.values(cand)
    ok = v1 >= need  # NaN fails
    if not ok.any():
        return cand[int(best_value(v1))].copy(), False
    dist = np.where(ok, np.abs(cand - u_nom).max(-1), math.inf)
    return cand[int(dist.argmin())].copy(), True  # a copy: cand may be shared


@functools.lru_cache(maxsize=16)
def _box_points(lo: float, hi: float, n: int) -> np.ndarray:
    """:func:`candidates` for one input: ``(n, 1)`` points evenly over ``[lo, hi]``."""
    one = np.zeros((1, 1))
    cand = np.array(candidates(one, one, np.array([lo]), np.array([hi]), n)[0])
    cand.flags.writeable = False  # shared by every call
    return cand
