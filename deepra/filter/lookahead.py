"""The one-step lookahead: move the QP's action toward the optimal control until its RK4
step passes the discrete-time condition ``V(x', t + dt) >= V + dt (-alpha(V) + margin)``.

:func:`lookahead` for a batch (torch in :meth:`SafetyFilter.filter_batch`, or numpy rows) and
:func:`lookahead_one` for the per-step call: the same choice.
"""

from __future__ import annotations

import numpy as np

from deepra.filter.constraint import A, namespace
from deepra.filter.onestep import OneState, OneStepCheck, best_value, segment, take_rows, weights


def lookahead(
    check: OneStepCheck, x: A, tau: A, p: A, u: A, u_opt: A, need: A, steps: int
) -> tuple[A, A]:
    """Per row, the first of ``steps + 1`` actions evenly on the segment from ``u`` to
    ``u_opt`` whose step reaches ``need``, else the one with the largest ``V(x')``; and
    whether one reached it. :func:`lookahead_one` is the same for one state."""
    cand = segment(u, u_opt, weights(steps + 1, u))  # (B, steps + 1, m)
    v1 = check.next_values(x, tau, p, cand, stop_at=need)
    ok = v1 >= need[:, None]  # NaN fails
    passed = ok.any(-1)
    if bool(ok[:, 0].all()):  # every row's own action passes (most control steps)
        return u, passed
    pick = namespace(ok).where(passed, (1 * ok).argmax(-1), best_value(v1))
    return take_rows(cand, pick), passed


def lookahead_one(
    one: OneState, u: np.ndarray, u_opt: np.ndarray, need: float, steps: int
) -> tuple[np.ndarray, bool]:
    """:func:`lookahead` at one state (the per-step call, ``u``, ``u_opt`` of shape ``(m,)``).
    The common case, a QP action that passes, costs one RK4 step and one value lookup."""
    v0 = one.value(u)  # the segment's first point, u itself
    if v0 >= need:  # the QP's own action passes (most control steps)
        return u, True
    cand = segment(u, u_opt, weights(steps + 1, u))  # (steps + 1, m)
    v1 = np.concatenate(([v0], one.values(cand[1:], stop_at=need)))
    ok = v1 >= need  # NaN fails
    if ok.any():
        return cand[int(ok.argmax())], True
    return cand[int(best_value(v1))], False
