"""The VB-CBF safety filter (paper eq. "qp_vb_cbf") over any :class:`ValueFunction`.

For a state ``x``, a time-to-go ``tau`` and a nominal action ``u_nom`` it returns

    argmin_{u in U} |u - u_nom|^2   s.t.   V_t + min_{d in D} grad V . f(x, u, d) >= -alpha(V) + margin,

the single linear constraint ``a . u >= b + margin`` of :mod:`deepra.filter.constraint`.
The per-step call (one state, numpy floats) and :meth:`SafetyFilter.filter_batch` (torch)
differ only in how they read ``V`` and the model and solve the projection: the constraint,
the lookahead (:mod:`~deepra.filter.lookahead`), the fallback (:mod:`~deepra.filter.fallback`)
and the RK4 step (:mod:`~deepra.filter.onestep`) are the same functions on both.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike
from torch import Tensor

from deepra.dynamics import ControlAffineDynamics
from deepra.filter.constraint import constraint_terms, margin_at
from deepra.filter.fallback import discrete_best, discrete_best_one, optimal_control
from deepra.filter.lookahead import lookahead, lookahead_one
from deepra.filter.onestep import OneStepCheck, takes_numpy_batches
from deepra.filter.qp import (
    CvxpyBoxQP,
    QPSolution,
    box_argmax,
    solve_box_halfspace,
    solve_box_halfspace_batch,
    solve_interval,
    vertex_1d,
)
from deepra.filter.settings import FILTER_KEYS, FilterSettings, SolverName
from deepra.value import ValueFunction

__all__ = [
    "FILTER_KEYS",
    "BatchFilterResult",
    "FilterResult",
    "FilterSettings",
    "SafetyFilter",
    "filter_from_config",
]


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
    (robustness to the value's first-order error, see the README's rollout study). With
    ``margin_band = V0`` the margin fades linearly from its full size at ``V <= 0`` to none
    at ``V >= V0``: it acts near the boundary, where the failures happen, and leaves the
    paper's constraint elsewhere.
    ``lookahead_dt`` (the control period, e.g. 0.01 s; ``None``: off) adds a discrete-time
    check of the chosen action: one RK4 step of the model under the disturbance worst for
    ``grad V`` must give ``V(x', t + dt) >= V + dt (-alpha(V) + margin)``. The continuous
    condition is exact only as ``dt -> 0``; under a zero-order hold its first-order error is
    what lets a state slip through a thin failure set. If the QP's action fails the check,
    the filter moves it toward the optimal control in ``LOOKAHEAD_CANDIDATES`` steps and
    takes the first that passes (or, if none does, the one with the largest ``V(x')``).
    ``fallback_candidates = N`` (needs ``lookahead_dt``) replaces the bang-bang optimal
    control of an infeasible QP, and the last resort of a failed check, by the discrete-time
    choice over ``N`` actions spread over the box (the segment to the optimal control when
    ``m > 1``): the one closest to ``u_nom`` that passes the one-step check, else the one with
    the largest ``V(x')``. On the cartpole, hanging down, one full-force step changes ``xdot``
    by 0.1, the target's whole half-width, so a bang-bang fallback near the deadline overshoots.
    ``solver``: ``"closed_form"`` (exact), ``"cvxpy"`` (a DPP problem built once), or
    ``"auto"``, which picks the closed form: the control set is a box and there is one
    constraint, so the closed form always applies.

    ``settings``: a :class:`FilterSettings` instead of the keyword arguments.

    Beyond the value's horizon (``tau > horizon``) the filter uses the frozen
    ``V(x, -horizon)`` with ``V_t = 0`` (docs/reference.md, conservative under Assumption 2).
    A nominal action outside the box is allowed and is projected like any other.
    """

    LOOKAHEAD_CANDIDATES = 4  # steps from the QP's action to the optimal control

    def __init__(
        self,
        dynamics: ControlAffineDynamics,
        value_fn: ValueFunction,
        alpha: float | Callable[[float], float] = 5.0,
        solver: SolverName = "auto",
        cvxpy_solver: str = "OSQP",
        cvxpy_options: dict | None = None,
        margin: float = 0.0,
        margin_band: float | None = None,
        lookahead_dt: float | None = None,
        fallback_candidates: int | None = None,
        settings: FilterSettings | None = None,
    ) -> None:
        if value_fn.state_dim != dynamics.state_dim:
            raise ValueError(
                f"value function has state_dim {value_fn.state_dim}, dynamics {dynamics.state_dim}"
            )
        if settings is None:
            settings = FilterSettings(
                alpha=alpha,
                solver=solver,
                cvxpy_solver=cvxpy_solver,
                cvxpy_options=cvxpy_options,
                margin=margin,
                margin_band=margin_band,
                lookahead_dt=lookahead_dt,
                fallback_candidates=fallback_candidates,
            )
        self.settings = settings
        k = settings.alpha
        self.alpha = k if callable(k) else lambda v: k * v
        self.dynamics = dynamics
        self.value_fn = value_fn
        self.margin = settings.margin
        self.margin_band = settings.margin_band
        self.lookahead_dt = settings.lookahead_dt
        self.fallback_candidates = settings.fallback_candidates
        self.solver = "closed_form" if settings.solver == "auto" else settings.solver
        self.lo = dynamics.u_lo.numpy().astype(np.float64)
        self.hi = dynamics.u_hi.numpy().astype(np.float64)
        self._lo1, self._hi1 = float(self.lo[0]), float(self.hi[0])
        self.horizon = float(value_fn.horizon)
        cd, rd = dynamics.disturbance_box(dynamics.d_lo)
        self._cd, self._rd = cd.numpy().astype(np.float64), rd.numpy().astype(np.float64)
        self._cd_list, self._rd_list = self._cd.tolist(), self._rd.tolist()
        # The default D (the identity: additive on every state) needs no product per step.
        self._additive_d = type(dynamics).D is ControlAffineDynamics.D and (
            dynamics.disturbance_dim == dynamics.state_dim
        )
        self._check_step: OneStepCheck | None = None
        if self.lookahead_dt is not None:
            self._check_step = OneStepCheck(
                dynamics,
                value_fn,
                self.lookahead_dt,
                self._cd,
                self._rd,
                self._additive_d,
                self.fallback_candidates is not None and takes_numpy_batches(dynamics),
            )
        self.qp: CvxpyBoxQP | None = None
        if self.solver == "cvxpy":
            self.qp = CvxpyBoxQP(
                self.lo, self.hi, settings.cvxpy_solver, dict(settings.cvxpy_options or {})
            )

    @property
    def one_step_check(self) -> OneStepCheck | None:
        """The discrete-time check behind the lookahead and the fallback (``V`` one RK4 step
        ahead under the worst disturbance); ``None`` without ``lookahead_dt``."""
        return self._check_step

    # --- inputs ---------------------------------------------------------------------------
    def _check(
        self, x: ArrayLike, tau: ArrayLike, u_nom: ArrayLike
    ) -> tuple[np.ndarray, float, np.ndarray]:
        n, m = self.dynamics.state_dim, self.dynamics.control_dim
        x_a = np.asarray(x, dtype=np.float64)
        if x_a.shape != (n,):
            raise ValueError(f"state must have shape ({n},), got {x_a.shape}")
        u = np.asarray(u_nom, dtype=np.float64)
        if u.shape != (m,):
            raise ValueError(f"nominal action must have shape ({m},), got {u.shape}")
        # One sum of Python floats tells finite inputs apart cheaply (numpy's costs ~1 us);
        # the full check only runs when it fails (a sum of finite numbers may overflow).
        if not math.isfinite(sum(x_a.tolist())) and not np.isfinite(x_a).all():
            raise ValueError(f"state is not finite: {x_a.tolist()}")
        if not math.isfinite(sum(u.tolist())) and not np.isfinite(u).all():
            raise ValueError(f"nominal action is not finite: {u.tolist()}")
        if isinstance(tau, int | float):
            tau_f = float(tau)
        else:
            tau_arr = np.asarray(tau, dtype=np.float64)
            if tau_arr.shape != ():
                raise ValueError(f"time-to-go must be a scalar, got shape {tau_arr.shape}")
            tau_f = float(tau_arr)
        if not (math.isfinite(tau_f) and tau_f >= 0):
            raise ValueError(f"time-to-go must be finite and >= 0, got {tau_f}")
        return x_a, tau_f, u

    # --- the constraint ---------------------------------------------------------------------
    def constraint(self, x: ArrayLike, tau: float) -> tuple[float, np.ndarray, float, np.ndarray]:
        """``(V, a, b, grad V)`` of the paper's constraint ``a . u >= b`` (no extra margin)."""
        x_a, tau_f, _ = self._check(x, tau, np.zeros(self.dynamics.control_dim))
        return self._constraint(x_a, tau_f)[:4]

    def _constraint(
        self, x: np.ndarray, tau: float
    ) -> tuple[float, np.ndarray, float, np.ndarray, float, tuple | None]:
        """``(V, a, b, grad V, alpha(V), (f0, G, D))`` at one state, in numpy floats."""
        horizon = self.horizon
        v, vt, p = self.value_fn.evaluate_one(x, -min(tau, horizon))
        if tau > horizon:  # the filter's own rule, not left to the value function
            vt = 0.0
        p_list = p.tolist()
        if not math.isfinite(sum(p_list)):
            nan = math.nan
            return v, np.full(self.dynamics.control_dim, nan), nan, p, nan, None
        terms = f0, G, D = self.dynamics.affine_terms(x)
        if not (math.isfinite(v) and math.isfinite(vt)):
            return v, p @ G, math.nan, p, math.nan, terms  # the fallback still uses grad V
        alpha_v = float(self.alpha(v))
        if G.shape[1] == 1:  # one input: plain floats, as numpy costs ~1 us a call here
            a1, b = self._one_input_terms(vt, p_list, terms, alpha_v)
            return v, np.array([a1]), b, p, alpha_v, terms
        a, b = constraint_terms(vt, p, f0, G, D, self._cd, self._rd, alpha_v, self._additive_d)
        return v, a, float(b), p, alpha_v, terms

    def _one_input_terms(
        self, vt: float, p: list[float], terms: tuple, alpha_v: float
    ) -> tuple[float, float]:
        """:func:`constraint_terms` for one input, in Python floats: ``(a, b)``."""
        f0, G, D = terms
        s = p if self._additive_d else (np.array(p) @ D).tolist()
        a = pf = worst_d = 0.0
        for pi, fi, (gi,) in zip(p, f0.tolist(), G.tolist(), strict=True):
            a += pi * gi
            pf += pi * fi
        for si, ci, ri in zip(s, self._cd_list, self._rd_list, strict=True):
            worst_d += si * ci - abs(si) * ri
        return a, -alpha_v - vt - pf - worst_d

    # --- one call ---------------------------------------------------------------------------
    @classmethod
    def from_settings(
        cls, settings: FilterSettings, dynamics: ControlAffineDynamics, value_fn: ValueFunction
    ) -> SafetyFilter:
        """The filter ``settings`` describe, on ``value_fn``: the one builder every app uses."""
        return cls(dynamics, value_fn, settings=settings)

    def __call__(self, x: ArrayLike, tau: float, u_nom: ArrayLike) -> FilterResult:
        """Filter ``u_nom`` at state ``x`` with time-to-go ``tau``; never raises on numerics."""
        x_a, tau_f, u_nom = self._check(x, tau, u_nom)
        try:
            v, a, b, grad, alpha_v, terms = self._constraint(x_a, tau_f)
        except Exception as e:  # a value function failing must not stop training either
            nan = np.full(self.dynamics.control_dim, math.nan)
            return self._fallback(u_nom, math.nan, nan, math.nan, f"value error: {e}", 0.0)
        if not (math.isfinite(v) and math.isfinite(b) and math.isfinite(sum(a.tolist()))):
            return self._fallback(u_nom, v, a, b, "non-finite value, gradient or dynamics", 0.0)
        extra = margin_at(v, self.margin, self.margin_band)
        start = time.perf_counter()
        try:
            sol = self._solve(u_nom, a, b + extra)
        except Exception as e:  # a solver bug must not stop training: fall back and say why
            sol = QPSolution(None, f"solver exception: {type(e).__name__}: {e}")
        elapsed = time.perf_counter() - start
        if not sol.ok and self.fallback_candidates is None:
            return self._fallback(u_nom, v, a, b, sol.status, elapsed)
        u, reason = sol.u, None if sol.ok else f"QP {sol.status}"
        if self._check_step is not None:  # the one-step check; terms: every step's first stage
            one = self._check_step.at(x_a, tau_f, grad, terms)
            # optimal_control (a is finite); for one input in floats (numpy costs ~3 us here)
            u_opt = (
                np.array([vertex_1d(float(a[0]), self._lo1, self._hi1)])
                if a.size == 1
                else box_argmax(a, self.lo, self.hi)
            )
            need = self._check_step.need(v, alpha_v, extra)
            if sol.ok:
                u, ok = lookahead_one(one, u, u_opt, need, self.LOOKAHEAD_CANDIDATES)
                if not ok:
                    reason = "lookahead: no candidate passes the one-step check"
            if reason is not None and self.fallback_candidates is not None:
                u, ok = discrete_best_one(
                    one, u_nom, u_opt, need, self.lo, self.hi, self.fallback_candidates
                )
                reason += "; best one-step action" + (" (passes)" if ok else "")
        if u.size == 1:
            u0, a0 = float(u[0]), float(a[0])
            change, slack = abs(u0 - float(u_nom[0])), a0 * u0 - b
        else:
            change, slack = float(np.max(np.abs(u - u_nom))), float(a @ u - b)
        return FilterResult(
            action=u,
            intervened=change > 1e-9,
            value=v,
            margin=slack,
            fallback=reason is not None,
            reason=reason,
            solve_time_s=elapsed,
        )

    def _solve(self, u_nom: np.ndarray, a: np.ndarray, b: float) -> QPSolution:
        if self.qp is not None:
            return self.qp.solve(u_nom, a, b)
        if a.size == 1:  # the cartpole's case, in plain floats (numpy costs ~10 us here)
            u = solve_interval(float(u_nom[0]), float(a[0]), b, self._lo1, self._hi1)
            return QPSolution(u, "infeasible" if u is None else "optimal")
        return solve_box_halfspace(u_nom, a, b, self.lo, self.hi)

    def _fallback(
        self, u_nom: np.ndarray, v: float, a: np.ndarray, b: float, reason: str, elapsed: float
    ) -> FilterResult:
        """The HJ optimal control (:func:`optimal_control`), as a :class:`FilterResult`."""
        if a.size == 1:  # one input, in plain floats
            a0 = float(a[0])
            u0 = vertex_1d(a0, self._lo1, self._hi1)
            u, change = np.array([u0]), abs(u0 - float(u_nom[0]))
            slack = a0 * u0 - b if math.isfinite(a0) and math.isfinite(b) else math.nan
        else:
            u = optimal_control(a, self.lo, self.hi)
            change = float(np.max(np.abs(u - u_nom)))
            finite = bool(np.isfinite(a).all())
            slack = float(a @ u - b) if finite and math.isfinite(b) else math.nan
        return FilterResult(
            action=u,
            intervened=change > 1e-9,
            value=v,
            margin=slack,
            fallback=True,
            reason=f"fallback to optimal control: {reason}",
            solve_time_s=elapsed,
        )

    # --- many states at once (evaluation, plots, vectorised rollouts) ------------------------
    def filter_batch(
        self, x: Tensor | ArrayLike, tau: Tensor | ArrayLike, u_nom: Tensor | ArrayLike
    ) -> BatchFilterResult:
        """The closed form over a batch: ``x (B, n)``, ``tau`` scalar or ``(B,)``, ``u_nom (B, m)``.

        Same answers as :meth:`__call__` with the closed-form solver (float64, on the device
        of ``x``); rows whose QP is infeasible or whose value is not finite fall back to the
        optimal control, as in a single call.
        """
        n, m = self.dynamics.state_dim, self.dynamics.control_dim
        x = torch.as_tensor(x, dtype=torch.float64)
        dev = x.device
        u_nom = torch.as_tensor(u_nom, dtype=torch.float64, device=dev)
        if x.ndim != 2 or x.shape[1] != n:
            raise ValueError(f"states must have shape (B, {n}), got {tuple(x.shape)}")
        bsz = x.shape[0]
        if u_nom.shape != (bsz, m):
            raise ValueError(
                f"nominal actions must have shape ({bsz}, {m}), got {tuple(u_nom.shape)}"
            )
        tau = torch.as_tensor(tau, dtype=torch.float64, device=dev)
        if tau.ndim == 0:
            tau = tau.expand(bsz)
        if tau.shape != (bsz,):
            raise ValueError(
                f"time-to-go must be a scalar or shape ({bsz},), got {tuple(tau.shape)}"
            )
        for name, arr in (("states", x), ("nominal actions", u_nom), ("time-to-go", tau)):
            if not bool(torch.isfinite(arr).all()):
                raise ValueError(f"{name} are not all finite")
        if bool((tau < 0).any()):
            raise ValueError("time-to-go must be >= 0")

        frozen = tau > self.horizon
        ev = self.value_fn.evaluate(x, -tau.clamp(max=self.horizon))
        v = ev.value.to(torch.float64)
        vt = torch.where(frozen, torch.zeros_like(v), ev.dvdt.to(torch.float64))
        p = ev.grad.to(torch.float64)
        dyn = self.dynamics
        f0 = dyn.f0(x)
        cd, rd = (torch.as_tensor(c, device=dev) for c in (self._cd, self._rd))
        alpha_v = self.alpha(v)
        D = None if self._additive_d else dyn.D(x)
        a, b = constraint_terms(vt, p, f0, dyn.G(x), D, cd, rd, alpha_v, self._additive_d)
        lo = self.dynamics.u_lo.to(dev, torch.float64).expand(bsz, m)
        hi = self.dynamics.u_hi.to(dev, torch.float64).expand(bsz, m)
        extra = margin_at(v, self.margin, self.margin_band)
        u, feasible = solve_box_halfspace_batch(u_nom, a, b + extra, lo, hi)
        finite = torch.isfinite(v) & torch.isfinite(b) & torch.isfinite(a).all(-1)
        fallback = ~(feasible & finite)
        u_opt = optimal_control(a, lo, hi)
        u = torch.where(fallback.unsqueeze(-1), u_opt, u)
        if self._check_step is not None:
            need = self._check_step.need(v, alpha_v, extra)
            if bool((~fallback).any()):
                i = (~fallback).nonzero().squeeze(-1)
                act, ok = lookahead(
                    self._check_step,
                    *(t[i] for t in (x, tau, p, u, u_opt, need)),
                    self.LOOKAHEAD_CANDIDATES,
                )
                u = u.index_put((i,), act)
                fallback = fallback.index_put((i,), ~ok)
            i = (fallback & finite).nonzero().squeeze(-1)
            if self.fallback_candidates is not None and i.numel():
                act, _ = discrete_best(
                    self._check_step,
                    *(t[i] for t in (x, tau, p, u_nom, u_opt, need, lo, hi)),
                    self.fallback_candidates,
                )
                u = u.index_put((i,), act)
        au = (a * u).sum(-1)
        return BatchFilterResult(
            action=u,
            intervened=(u - u_nom).abs().amax(-1) > 1e-9,
            value=v,
            margin=au - b,
            fallback=fallback,
            rate=vt + (p * f0).sum(-1) + au,
            grad=p,
        )


@dataclass(frozen=True)
class BatchFilterResult:
    """:class:`FilterResult` for a batch, as tensors: ``action (B, m)``, ``grad (B, n)``, the
    rest ``(B,)``. ``grad`` is ``grad V`` where the filter read it (the state, the time to go
    frozen at the horizon): what an adversarial disturbance attacks.

    ``rate`` is the first-order prediction ``V_t + grad V . f(x, u, 0)`` of ``dV/dt`` at the
    returned action without disturbance: comparing it with the realised change of ``V`` over a
    control step measures how far the linearised constraint is from the truth.
    """

    action: Tensor
    intervened: Tensor
    value: Tensor
    margin: Tensor
    fallback: Tensor
    rate: Tensor
    grad: Tensor


def filter_from_config(
    dynamics: ControlAffineDynamics, value_fn: ValueFunction, cfg: Mapping[str, Any]
) -> SafetyFilter:
    """A :class:`SafetyFilter` from an app's ``filter`` config node (:class:`FilterSettings`)."""
    return SafetyFilter.from_settings(FilterSettings.from_config(cfg), dynamics, value_fn)
