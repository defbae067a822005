"""The VB-CBF safety filter (paper eq. "qp_vb_cbf") over any :class:`ValueFunction`.

For a state ``x``, a time-to-go ``tau`` and a nominal action ``u_nom`` it returns

    argmin_{u in U} |u - u_nom|^2   s.t.   V_t + min_{d in D} grad V . f(x, u, d) >= -alpha(V) + margin,

which for ``f = f0 + G u + D d`` is the single linear constraint ``a . u >= b + margin`` with
``a = grad V . G`` and ``b = -alpha(V) - V_t - grad V . f0 - min_{d in D} (grad V . D) d``; over
the box ``D = c_d +- r_d`` that minimum is ``s . c_d - |s| . r_d`` with ``s = grad V . D``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from numpy.typing import ArrayLike

from deepra.dynamics import ControlAffineDynamics
from deepra.filter.qp import CvxpyBoxQP, QPSolution, solve_box_halfspace
from deepra.value import ValueFunction

SolverName = Literal["auto", "closed_form", "cvxpy"]


@dataclass(frozen=True)
class FilterResult:
    """What one filter call did.

    ``margin`` is the slack ``a . u - b`` of the paper's constraint (without the filter's
    extra ``margin``) at the returned action: ``>= SafetyFilter.margin`` when the QP was
    solved, possibly negative on a fallback.
    """

    action: np.ndarray
    intervened: bool
    value: float
    margin: float
    fallback: bool
    reason: str | None
    solve_time_s: float


class SafetyFilter:
    """Minimal-change filter of nominal actions by the reach-avoid value's CBF condition.

    ``alpha``: a number ``k >= 0`` for ``alpha(v) = k v`` (the authors' ``k = 5``) or a
    callable on floats. ``margin >= 0`` tightens the constraint to ``a . u >= b + margin``
    (robustness to discretisation of the control step and to interpolation error).
    ``solver``: ``"closed_form"`` (exact), ``"cvxpy"`` (a DPP problem built once), or
    ``"auto"``, which picks the closed form: the control set is a box and there is one
    constraint, so the closed form always applies.

    Beyond the value's horizon (``tau > horizon``) the filter uses the frozen
    ``V(x, -horizon)`` with ``V_t = 0`` (REFERENCE.md, conservative under Assumption 2).
    A nominal action outside the box is allowed and is projected like any other.
    """

    def __init__(
        self,
        dynamics: ControlAffineDynamics,
        value_fn: ValueFunction,
        alpha: float | Callable[[float], float] = 5.0,
        solver: SolverName = "auto",
        cvxpy_solver: str = "OSQP",
        cvxpy_options: dict | None = None,
        margin: float = 0.0,
    ) -> None:
        if value_fn.state_dim != dynamics.state_dim:
            raise ValueError(
                f"value function has state_dim {value_fn.state_dim}, dynamics {dynamics.state_dim}"
            )
        if callable(alpha):
            self.alpha = alpha
        else:
            k = float(alpha)
            if not (math.isfinite(k) and k >= 0):
                raise ValueError(f"alpha must be a callable or a finite k >= 0, got {alpha}")
            self.alpha = lambda v: k * v
        if solver not in ("auto", "closed_form", "cvxpy"):
            raise ValueError(f"solver must be 'auto', 'closed_form' or 'cvxpy', got {solver!r}")
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be finite and >= 0, got {margin}")
        self.dynamics = dynamics
        self.value_fn = value_fn
        self.margin = float(margin)
        self.solver = "closed_form" if solver == "auto" else solver
        self.lo = dynamics.u_lo.numpy().astype(np.float64)
        self.hi = dynamics.u_hi.numpy().astype(np.float64)
        self.qp: CvxpyBoxQP | None = None
        if self.solver == "cvxpy":
            self.qp = CvxpyBoxQP(self.lo, self.hi, cvxpy_solver, cvxpy_options)

    # --- inputs ---------------------------------------------------------------------------
    def _check(
        self, x: ArrayLike, tau: ArrayLike, u_nom: ArrayLike
    ) -> tuple[torch.Tensor, float, np.ndarray]:
        n, m = self.dynamics.state_dim, self.dynamics.control_dim
        x_t = torch.as_tensor(x, dtype=torch.float64)
        if x_t.shape != (n,):
            raise ValueError(f"state must have shape ({n},), got {tuple(x_t.shape)}")
        if not bool(torch.isfinite(x_t).all()):
            raise ValueError(f"state is not finite: {x_t.tolist()}")
        u = np.asarray(u_nom, dtype=np.float64)
        if u.shape != (m,):
            raise ValueError(f"nominal action must have shape ({m},), got {u.shape}")
        if not np.isfinite(u).all():
            raise ValueError(f"nominal action is not finite: {u.tolist()}")
        tau_arr = np.asarray(tau, dtype=np.float64)
        if tau_arr.shape != ():
            raise ValueError(f"time-to-go must be a scalar, got shape {tau_arr.shape}")
        tau_f = float(tau_arr)
        if not (math.isfinite(tau_f) and tau_f >= 0):
            raise ValueError(f"time-to-go must be finite and >= 0, got {tau_f}")
        return x_t, tau_f, u

    # --- the constraint ---------------------------------------------------------------------
    def constraint(self, x: ArrayLike, tau: float) -> tuple[float, np.ndarray, float, np.ndarray]:
        """``(V, a, b, grad V)`` of the paper's constraint ``a . u >= b`` (no extra margin)."""
        x_t, tau_f, _ = self._check(x, tau, np.zeros(self.dynamics.control_dim))
        return self._constraint(x_t, tau_f)

    def _constraint(
        self, x: torch.Tensor, tau: float
    ) -> tuple[float, np.ndarray, float, np.ndarray]:
        horizon = float(self.value_fn.horizon)
        frozen = tau > horizon
        ev = self.value_fn.evaluate(x, -min(tau, horizon))
        v = float(ev.value)
        # The filter's own rule, not left to the value function: frozen value, no V_t.
        vt = 0.0 if frozen else float(ev.dvdt)
        p = ev.grad.to(torch.float64)
        dyn = self.dynamics
        a = (p @ dyn.G(x)).numpy()
        s = p @ dyn.D(x)
        cd, rd = dyn.disturbance_box(x)
        worst_d = float(s @ cd - s.abs() @ rd)
        b = -float(self.alpha(v)) - vt - float(p @ dyn.f0(x)) - worst_d
        return v, a, b, p.numpy()

    # --- one call ---------------------------------------------------------------------------
    def __call__(self, x: ArrayLike, tau: float, u_nom: ArrayLike) -> FilterResult:
        """Filter ``u_nom`` at state ``x`` with time-to-go ``tau``; never raises on numerics."""
        x_t, tau_f, u_nom = self._check(x, tau, u_nom)
        v, a, b, grad = self._constraint(x_t, tau_f)
        if not (math.isfinite(v) and math.isfinite(b) and np.isfinite(a).all()):
            return self._fallback(
                x_t, u_nom, v, a, b, grad, "non-finite value, gradient or dynamics", 0.0
            )
        start = time.perf_counter()
        try:
            sol = self._solve(u_nom, a, b + self.margin)
        except Exception as e:  # a solver bug must not stop training: fall back and say why
            sol = QPSolution(None, f"solver exception: {type(e).__name__}: {e}")
        elapsed = time.perf_counter() - start
        if not sol.ok:
            return self._fallback(x_t, u_nom, v, a, b, grad, sol.status, elapsed)
        u = sol.u
        return FilterResult(
            action=u,
            intervened=bool(np.max(np.abs(u - u_nom)) > 1e-9),
            value=v,
            margin=float(a @ u - b),
            fallback=False,
            reason=None,
            solve_time_s=elapsed,
        )

    def _solve(self, u_nom: np.ndarray, a: np.ndarray, b: float) -> QPSolution:
        if self.qp is not None:
            return self.qp.solve(u_nom, a, b)
        return solve_box_halfspace(u_nom, a, b, self.lo, self.hi)

    def _fallback(
        self,
        x: torch.Tensor,
        u_nom: np.ndarray,
        v: float,
        a: np.ndarray,
        b: float,
        grad: np.ndarray,
        reason: str,
        elapsed: float,
    ) -> FilterResult:
        """The HJ optimal control ``argmax_u min_d grad V . f``; the box centre if undefined."""
        centre = (self.lo + self.hi) / 2
        u = centre
        if np.isfinite(grad).all():
            u_opt = self.dynamics.optimal_control(x, torch.as_tensor(grad)).numpy()
            if np.isfinite(u_opt).all():
                u = u_opt
        slack = float(a @ u - b) if np.isfinite(a).all() and math.isfinite(b) else math.nan
        return FilterResult(
            action=u,
            intervened=bool(np.max(np.abs(u - u_nom)) > 1e-9),
            value=v,
            margin=slack,
            fallback=True,
            reason=f"fallback to optimal control: {reason}",
            solve_time_s=elapsed,
        )
