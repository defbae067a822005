"""The one-step lookahead: move the QP's action toward the optimal control until its RK4
step passes the discrete-time condition ``V(x', t + dt) >= V + dt (-alpha(V) + margin)``.

One function for both paths: rows of a numpy batch of one (the per-step call) or of a torch
batch (:meth:`SafetyFilter.filter_batch`).
"""

from __future__ import annotations

import numpy as np

from deepra.filter.constraint import A, namespace
from deepra.filter.onestep import OneStepCheck, best_value, segment, take_rows, weights

_PASSED = np.ones(1, dtype=bool)
_PASSED.flags.writeable = False  # shared by every per-step call whose own action passes


def lookahead(
    check: OneStepCheck, x: A, tau: A, p: A, u: A, u_opt: A, need: A, steps: int
) -> tuple[A, A]:
    """Per row, the first of ``steps + 1`` actions evenly on the segment from ``u`` to
    ``u_opt`` whose step reaches ``need``, else the one with the largest ``V(x')``; and
    whether one reached it. The common case, a QP action that passes, costs one RK4 step and
    one value lookup per state on the per-step path."""
    if isinstance(x, np.ndarray) and len(x) == 1:  # the per-step call: no batch bookkeeping
        one = check.at(x[0], tau[0], p[0])
        v0 = one.value(u[0])  # the segment's first point, u itself
        if v0 >= need[0]:  # the QP's own action passes (most control steps)
            return u, _PASSED
        cand = segment(u, u_opt, weights(steps + 1, u))
        rest = one.values(cand[0, 1:], stop_at=need[0])
        v1 = np.concatenate(([v0], rest))[None]
    else:
        cand = segment(u, u_opt, weights(steps + 1, u))  # (B, steps + 1, m)
        v1 = check.next_values(x, tau, p, cand, stop_at=need)
    ok = v1 >= need[:, None]  # NaN fails
    passed = ok.any(-1)
    if bool(ok[:, 0].all()):  # every row's own action passes (most control steps)
        return u, passed
    pick = namespace(ok).where(passed, (1 * ok).argmax(-1), best_value(v1))
    return take_rows(cand, pick), passed
