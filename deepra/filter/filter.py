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
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch
from numpy.typing import ArrayLike
from torch import Tensor

from deepra.dynamics import ControlAffineDynamics
from deepra.filter.qp import CvxpyBoxQP, QPSolution, box_argmax, solve_box_halfspace
from deepra.value import ValueFunction

SolverName = Literal["auto", "closed_form", "cvxpy"]
# The keys of an app's ``filter`` config node that :func:`filter_from_config` reads.
FILTER_KEYS = frozenset(
    {"alpha", "margin", "margin_band", "lookahead_dt", "fallback_candidates", "solver"}
)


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

    Beyond the value's horizon (``tau > horizon``) the filter uses the frozen
    ``V(x, -horizon)`` with ``V_t = 0`` (REFERENCE.md, conservative under Assumption 2).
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
        if margin_band is not None and not (math.isfinite(margin_band) and margin_band > 0):
            raise ValueError(f"margin_band must be None or finite and > 0, got {margin_band}")
        self.margin = float(margin)
        self.margin_band = None if margin_band is None else float(margin_band)
        if lookahead_dt is not None and not (math.isfinite(lookahead_dt) and lookahead_dt > 0):
            raise ValueError(f"lookahead_dt must be None or finite and > 0, got {lookahead_dt}")
        self.lookahead_dt = None if lookahead_dt is None else float(lookahead_dt)
        if fallback_candidates is not None:
            if isinstance(fallback_candidates, bool) or not isinstance(fallback_candidates, int):
                raise ValueError(
                    f"fallback_candidates must be None or an integer >= 2, got {fallback_candidates!r}"
                )
            if fallback_candidates < 2:
                raise ValueError(f"fallback_candidates must be >= 2, got {fallback_candidates}")
            if self.lookahead_dt is None:
                raise ValueError("fallback_candidates needs lookahead_dt (the one-step check)")
        self.fallback_candidates = fallback_candidates
        self._numpy_batches = fallback_candidates is not None and _takes_numpy_batches(dynamics)
        self.solver = "closed_form" if solver == "auto" else solver
        self.lo = dynamics.u_lo.numpy().astype(np.float64)
        self.hi = dynamics.u_hi.numpy().astype(np.float64)
        self._lo1, self._hi1 = float(self.lo[0]), float(self.hi[0])
        self.horizon = float(value_fn.horizon)
        cd, rd = dynamics.disturbance_box(dynamics.d_lo)
        self._cd, self._rd = cd.numpy().astype(np.float64), rd.numpy().astype(np.float64)
        # The default D (the identity: additive on every state) needs no product per step.
        self._additive_d = type(dynamics).D is ControlAffineDynamics.D and (
            dynamics.disturbance_dim == dynamics.state_dim
        )
        self.qp: CvxpyBoxQP | None = None
        if self.solver == "cvxpy":
            self.qp = CvxpyBoxQP(self.lo, self.hi, cvxpy_solver, cvxpy_options)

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
        # One sum tells finite inputs apart cheaply; the full check only runs when it fails.
        if not math.isfinite(float(x_a.sum())) and not np.isfinite(x_a).all():
            raise ValueError(f"state is not finite: {x_a.tolist()}")
        if not math.isfinite(float(u.sum())) and not np.isfinite(u).all():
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
        return self._constraint(x_a, tau_f)

    def _constraint(self, x: np.ndarray, tau: float) -> tuple[float, np.ndarray, float, np.ndarray]:
        horizon = self.horizon
        v, vt, p = self.value_fn.evaluate_one(x, -min(tau, horizon))
        if tau > horizon:  # the filter's own rule, not left to the value function
            vt = 0.0
        f0, G, D = self.dynamics.affine_terms(x)
        if not math.isfinite(float(p.sum())):
            return v, np.full(self.dynamics.control_dim, math.nan), math.nan, p
        a = p @ G  # kept when only V or V_t is not finite: the fallback still uses grad V
        if not (math.isfinite(v) and math.isfinite(vt)):
            return v, a, math.nan, p
        s = p if self._additive_d else p @ D
        worst_d = float(s @ self._cd - np.abs(s) @ self._rd)
        b = -float(self.alpha(v)) - vt - float(p @ f0) - worst_d
        return v, a, b, p

    # --- one call ---------------------------------------------------------------------------
    def __call__(self, x: ArrayLike, tau: float, u_nom: ArrayLike) -> FilterResult:
        """Filter ``u_nom`` at state ``x`` with time-to-go ``tau``; never raises on numerics."""
        x_a, tau_f, u_nom = self._check(x, tau, u_nom)
        try:
            v, a, b, grad = self._constraint(x_a, tau_f)
        except Exception as e:  # a value function failing must not stop training either
            nan = np.full(self.dynamics.control_dim, math.nan)
            return self._fallback(u_nom, math.nan, nan, math.nan, f"value error: {e}", 0.0)
        if not (math.isfinite(v) and math.isfinite(b) and math.isfinite(float(a.sum()))):
            return self._fallback(u_nom, v, a, b, "non-finite value, gradient or dynamics", 0.0)
        start = time.perf_counter()
        try:
            sol = self._solve(u_nom, a, b + self._margin_at(v))
        except Exception as e:  # a solver bug must not stop training: fall back and say why
            sol = QPSolution(None, f"solver exception: {type(e).__name__}: {e}")
        elapsed = time.perf_counter() - start
        if not sol.ok and self.fallback_candidates is None:
            return self._fallback(u_nom, v, a, b, sol.status, elapsed)
        u, reason = sol.u, None if sol.ok else f"QP {sol.status}"
        if sol.ok and self.lookahead_dt is not None:
            u, ok = self._lookahead_one(x_a, tau_f, v, grad, u, box_argmax(a, self.lo, self.hi))
            if not ok:
                reason = "lookahead: no candidate passes the one-step check"
        if reason is not None and self.fallback_candidates is not None:
            u_opt = box_argmax(a, self.lo, self.hi)
            u, ok = self._discrete_best_one(x_a, tau_f, v, grad, u_nom, u_opt)
            reason += "; best one-step action" + (" (passes)" if ok else "")
        if u.size == 1:
            change, slack = abs(float(u[0]) - float(u_nom[0])), float(a[0]) * float(u[0]) - b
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

    def _lookahead_one(
        self, x: np.ndarray, tau: float, v: float, p: np.ndarray, u: np.ndarray, u_opt: np.ndarray
    ) -> tuple[np.ndarray, bool]:
        """:meth:`_lookahead` for one state in numpy floats (the per-step path): the common
        case, a QP action that passes, costs one RK4 step and one value lookup."""
        dyn, dt = self.dynamics, self.lookahead_dt
        at_x = dyn.affine_terms(x)  # shared by every candidate's first RK4 stage
        s = p if self._additive_d else p @ at_x[2]
        d = self._cd - self._rd * np.sign(s)
        need = v + dt * (-float(self.alpha(v)) + self._margin_at(v))
        t1 = -min(max(tau - dt, 0.0), self.horizon)
        best, best_v = u, -math.inf
        for w in np.linspace(0.0, 1.0, self.LOOKAHEAD_CANDIDATES + 1):
            c = u + w * (u_opt - u)
            v1 = self.value_fn.evaluate_one(self._rk4_one(x, at_x, c, d, dt), t1)[0]
            if v1 >= need:
                return c, True
            if v1 > best_v:
                best, best_v = c, v1
        return best, False

    def _rk4_one(
        self, x: np.ndarray, at_x: tuple, u: np.ndarray, d: np.ndarray, dt: float
    ) -> np.ndarray:
        """One RK4 step of the model at one state (``at_x``: its ``(f0, G, D)``), ``u`` and
        ``d`` held, periodic dims wrapped."""

        def f(terms: tuple) -> np.ndarray:
            f0, G, D = terms
            return f0 + G @ u + D @ d

        aff = self.dynamics.affine_terms
        k1 = f(at_x)
        k2 = f(aff(x + 0.5 * dt * k1))
        k3 = f(aff(x + 0.5 * dt * k2))
        k4 = f(aff(x + dt * k3))
        x1 = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        for i in self.dynamics.periodic_dims:
            x1[i] = (x1[i] + math.pi) % (2 * math.pi) - math.pi
        return x1

    def _lookahead(
        self, x: Tensor, tau: Tensor, v: Tensor, p: Tensor, u: Tensor, u_opt: Tensor, extra: Tensor
    ) -> tuple[Tensor, Tensor]:
        """The first action on the segment from ``u`` to ``u_opt`` whose RK4 step passes the
        discrete-time condition, per row of the batch, and whether one did."""
        dyn, dt = self.dynamics, self.lookahead_dt
        bsz, n = x.shape
        k = self.LOOKAHEAD_CANDIDATES
        w = torch.linspace(0.0, 1.0, k + 1, dtype=x.dtype, device=x.device)
        cand = u[:, None, :] + w[None, :, None] * (u_opt - u)[:, None, :]  # (B, k+1, m)
        s = (p.unsqueeze(-2) @ dyn.D(x)).squeeze(-2)
        cd, rd = dyn.disturbance_box(x)
        d = cd - rd * torch.sign(s)  # the corner of D worst for grad V
        d = torch.broadcast_to(d, s.shape)
        rep = k + 1
        x1 = dyn.rk4_step(
            x.repeat_interleave(rep, 0),
            cand.reshape(bsz * rep, -1),
            d.repeat_interleave(rep, 0),
            dt,
        )
        t1 = -(tau - dt).clamp(min=0.0, max=self.horizon)
        v1 = self.value_fn.value(x1, t1.repeat_interleave(rep, 0)).to(x.dtype).reshape(bsz, rep)
        need = v + dt * (-self.alpha(v) + extra)
        ok = v1 >= need[:, None]
        pick = torch.where(ok.any(-1), ok.to(torch.int8).argmax(-1), v1.argmax(-1))
        return cand[torch.arange(bsz), pick], ok.any(-1)

    def _discrete_best_one(
        self,
        x: np.ndarray,
        tau: float,
        v: float,
        p: np.ndarray,
        u_nom: np.ndarray,
        u_opt: np.ndarray,
    ) -> tuple[np.ndarray, bool]:
        """:meth:`_discrete_best` for one state in numpy floats (the per-step path)."""
        dt = self.lookahead_dt
        c = self._candidates(u_nom[None], u_opt[None])[0]
        at_x = self.dynamics.affine_terms(x)
        s = p if self._additive_d else p @ at_x[2]
        d = self._cd - self._rd * np.sign(s)
        need = v + dt * (-float(self.alpha(v)) + self._margin_at(v))
        t1 = -min(max(tau - dt, 0.0), self.horizon)
        v1 = self.value_fn.values_at(self._rk4_many(x, at_x, c, d, dt), t1)
        ok = v1 >= need  # NaN fails, as in the batch path
        if ok.any():
            dist = np.where(ok, np.abs(c - u_nom).max(-1), math.inf)
            return c[int(np.argmin(dist))], True
        return c[int(np.argmax(np.nan_to_num(v1, nan=-math.inf)))], False

    def _rk4_many(
        self, x: np.ndarray, at_x: tuple, u: np.ndarray, d: np.ndarray, dt: float
    ) -> np.ndarray:
        """:meth:`_rk4_one` from one state for each row of ``u`` ``(K, m)``, in one numpy pass
        when the dynamics take numpy batches (written with ``xp``), else one by one."""
        dyn = self.dynamics
        if not self._numpy_batches:
            return np.stack([self._rk4_one(x, at_x, ui, d, dt) for ui in u])

        def f(z: np.ndarray) -> np.ndarray:
            return dyn.f0(z) + (dyn.G(z) @ u[..., None])[..., 0] + dyn.D(z) @ d

        z = np.broadcast_to(x, (len(u), len(x)))
        k1 = at_x[0] + u @ at_x[1].T + at_x[2] @ d
        k2 = f(z + 0.5 * dt * k1)
        k3 = f(z + 0.5 * dt * k2)
        k4 = f(z + dt * k3)
        x1 = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        for i in dyn.periodic_dims:
            x1[:, i] = (x1[:, i] + math.pi) % (2 * math.pi) - math.pi
        return x1

    def _candidates(self, u_nom: np.ndarray, u_opt: np.ndarray) -> np.ndarray:
        """``(B, N, m)`` actions for the discrete-time fallback (``u_nom``, ``u_opt``:
        ``(B, m)``): ``N`` evenly over the box for one control, else ``N`` on the segment
        from the clipped ``u_nom`` to ``u_opt``."""
        w = np.linspace(0.0, 1.0, self.fallback_candidates)
        if u_nom.shape[-1] == 1:
            return np.broadcast_to(
                self.lo + w[:, None] * (self.hi - self.lo), (len(u_nom), len(w), 1)
            )
        u0 = np.clip(u_nom, self.lo, self.hi)
        return u0[:, None, :] + w[None, :, None] * (u_opt - u0)[:, None, :]

    def _discrete_best(
        self,
        x: Tensor,
        tau: Tensor,
        v: Tensor,
        p: Tensor,
        u_nom: Tensor,
        u_opt: Tensor,
        extra: Tensor,
    ) -> tuple[Tensor, Tensor]:
        """The fallback's discrete-time choice per row: of the candidate actions, the one
        closest to ``u_nom`` whose RK4 step passes ``V(x') >= V + dt (-alpha(V) + extra)``
        under the disturbance worst for ``grad V``, else the one with the largest ``V(x')``;
        and whether one passed."""
        dyn, dt = self.dynamics, self.lookahead_dt
        cand = self._candidates(u_nom.cpu().numpy(), u_opt.cpu().numpy())
        cand = torch.as_tensor(np.ascontiguousarray(cand), device=x.device)
        bsz, k, m = cand.shape
        s = (p.unsqueeze(-2) @ dyn.D(x)).squeeze(-2)
        cd, rd = dyn.disturbance_box(x)
        d = torch.broadcast_to(cd - rd * torch.sign(s), s.shape)
        x1 = dyn.rk4_step(
            x.repeat_interleave(k, 0), cand.reshape(bsz * k, m), d.repeat_interleave(k, 0), dt
        )
        t1 = -(tau - dt).clamp(min=0.0, max=self.horizon)
        v1 = self.value_fn.value(x1, t1.repeat_interleave(k, 0)).to(torch.float64)
        v1 = torch.nan_to_num(v1.reshape(bsz, k), nan=-math.inf)
        ok = v1 >= (v + dt * (-self.alpha(v) + extra))[:, None]
        dist = (cand - u_nom[:, None, :]).abs().amax(-1)
        pick = torch.where(ok.any(-1), torch.where(ok, dist, math.inf).argmin(-1), v1.argmax(-1))
        return cand[torch.arange(bsz), pick], ok.any(-1)

    def _margin_at(self, v: float) -> float:
        """The constraint's extra slack at value ``v``: constant, or faded out over the band."""
        if self.margin_band is None:
            return self.margin
        return self.margin * min(max(1.0 - v / self.margin_band, 0.0), 1.0)

    def _solve(self, u_nom: np.ndarray, a: np.ndarray, b: float) -> QPSolution:
        if self.qp is not None:
            return self.qp.solve(u_nom, a, b)
        if a.size == 1:  # the cartpole's case, in plain floats (numpy costs ~10 us here)
            lo, hi, a0, un = self._lo1, self._hi1, float(a[0]), float(u_nom[0])
            u0 = min(max(un, lo), hi)
            if a0 * u0 >= b:
                return QPSolution(np.array([u0]), "optimal")
            if a0 * (hi if a0 > 0 else lo if a0 < 0 else (lo + hi) / 2) < b:
                return QPSolution(None, "infeasible")
            return QPSolution(np.array([min(max(b / a0, lo), hi)]), "optimal")
        return solve_box_halfspace(u_nom, a, b, self.lo, self.hi)

    def _fallback(
        self, u_nom: np.ndarray, v: float, a: np.ndarray, b: float, reason: str, elapsed: float
    ) -> FilterResult:
        """The HJ optimal control ``argmax_u grad V . G u`` (the disturbance term does not
        depend on ``u``, so this is ``argmax_u min_d grad V . f``); the box centre if ``a`` is
        not finite."""
        finite = bool(np.isfinite(a).all())
        u = box_argmax(a, self.lo, self.hi) if finite else (self.lo + self.hi) / 2
        slack = float(a @ u - b) if finite and math.isfinite(b) else math.nan
        return FilterResult(
            action=u,
            intervened=bool(np.max(np.abs(u - u_nom)) > 1e-9),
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
        a = (p.unsqueeze(-2) @ dyn.G(x)).squeeze(-2)
        s = (p.unsqueeze(-2) @ dyn.D(x)).squeeze(-2)
        cd, rd = dyn.disturbance_box(x)
        worst_d = (s * cd - s.abs() * rd).sum(-1)
        b = -self.alpha(v) - vt - (p * dyn.f0(x)).sum(-1) - worst_d
        lo = self.dynamics.u_lo.to(dev, torch.float64).expand(bsz, m)
        hi = self.dynamics.u_hi.to(dev, torch.float64).expand(bsz, m)
        if self.margin_band is None:
            extra = self.margin
        else:
            extra = self.margin * (1 - v / self.margin_band).clamp(0, 1)
        u, feasible = _project_batch(u_nom, a, b + extra, lo, hi)
        finite = torch.isfinite(v) & torch.isfinite(b) & torch.isfinite(a).all(-1)
        fallback = ~(feasible & finite)
        u_opt = torch.where(a > 0, hi, torch.where(a < 0, lo, (lo + hi) / 2))
        u_opt = torch.where(torch.isfinite(a), u_opt, (lo + hi) / 2)
        u = torch.where(fallback.unsqueeze(-1), u_opt, u)
        extra_t = extra if torch.is_tensor(extra) else torch.full_like(v, extra)
        if self.lookahead_dt is not None and bool((~fallback).any()):
            i = (~fallback).nonzero().squeeze(-1)
            act, ok = self._lookahead(x[i], tau[i], v[i], p[i], u[i], u_opt[i], extra_t[i])
            u = u.index_put((i,), act)
            fallback = fallback.index_put((i,), ~ok)
        if self.fallback_candidates is not None:
            i = (fallback & finite).nonzero().squeeze(-1)
            if i.numel():
                act, _ = self._discrete_best(
                    x[i], tau[i], v[i], p[i], u_nom[i], u_opt[i], extra_t[i]
                )
                u = u.index_put((i,), act)
        au = (a * u).sum(-1)
        return BatchFilterResult(
            action=u,
            intervened=(u - u_nom).abs().amax(-1) > 1e-9,
            value=v,
            margin=au - b,
            fallback=fallback,
            rate=vt + (p * dyn.f0(x)).sum(-1) + au,
        )


@dataclass(frozen=True)
class BatchFilterResult:
    """:class:`FilterResult` for a batch, as tensors: ``action (B, m)``, the rest ``(B,)``.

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


def _takes_numpy_batches(dyn: ControlAffineDynamics) -> bool:
    """Whether ``f0``, ``G`` and ``D`` return numpy arrays for a numpy batch of states (the
    dynamics are written with ``xp``), so that many RK4 steps can run as one numpy pass."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            z = np.zeros((2, dyn.state_dim))
            return all(isinstance(fn(z), np.ndarray) for fn in (dyn.f0, dyn.G, dyn.D))
    except Exception:
        return False


def filter_from_config(
    dynamics: ControlAffineDynamics, value_fn: ValueFunction, cfg: Mapping[str, Any]
) -> SafetyFilter:
    """A :class:`SafetyFilter` from an app's ``filter`` config node (``alpha``, ``margin``,
    ``solver`` and optionally ``margin_band``, ``lookahead_dt`` and ``fallback_candidates``)."""
    return SafetyFilter(
        dynamics,
        value_fn,
        alpha=float(cfg["alpha"]),
        margin=float(cfg["margin"]),
        margin_band=cfg.get("margin_band"),
        lookahead_dt=cfg.get("lookahead_dt"),
        fallback_candidates=cfg.get("fallback_candidates"),
        solver=cfg["solver"],
    )


def _project_batch(
    u_nom: Tensor, a: Tensor, b: Tensor, lo: Tensor, hi: Tensor
) -> tuple[Tensor, Tensor]:
    """Row-wise :func:`solve_box_halfspace`: the projection and whether it exists.

    The multiplier walk of the scalar version, vectorised: ``phi(lam) = a . clip(u_nom +
    lam a)`` is evaluated at every row's sorted kinks at once, and the segment that crosses
    ``b`` is interpolated linearly (exact, since ``phi`` is piecewise linear).
    """
    u0 = torch.minimum(torch.maximum(u_nom, lo), hi)
    vertex = torch.where(a > 0, hi, torch.where(a < 0, lo, (lo + hi) / 2))
    feasible = (a * vertex).sum(-1) >= b
    done = (a * u0).sum(-1) >= b
    scale = a.abs().amax(-1, keepdim=True).clamp(min=1e-300)
    a_hat = a / scale
    nz = a_hat != 0
    with torch.no_grad():
        safe = torch.where(nz, a_hat, torch.ones_like(a_hat))
        kinks = torch.cat([(lo - u_nom) / safe, (hi - u_nom) / safe], dim=-1)
        kinks = torch.where(torch.cat([nz, nz], -1) & (kinks > 0), kinks, torch.zeros_like(kinks))
        lam = torch.cat([torch.zeros_like(kinks[:, :1]), kinks.sort(-1).values], dim=-1)
        pts = torch.minimum(
            torch.maximum(
                u_nom.unsqueeze(1) + lam.unsqueeze(-1) * a_hat.unsqueeze(1), lo.unsqueeze(1)
            ),
            hi.unsqueeze(1),
        )
        phi = (pts * a.unsqueeze(1)).sum(-1)  # nondecreasing in lam
        hit = phi >= b.unsqueeze(-1)
        j = hit.to(torch.int8).argmax(-1).clamp(min=1)  # first kink at or past b
        any_hit = hit.any(-1)
        lam0, lam1 = lam.gather(1, (j - 1)[:, None])[:, 0], lam.gather(1, j[:, None])[:, 0]
        phi0, phi1 = phi.gather(1, (j - 1)[:, None])[:, 0], phi.gather(1, j[:, None])[:, 0]
        gap = torch.where(phi1 > phi0, phi1 - phi0, torch.ones_like(phi1))
        lam_star = lam0 + (b - phi0).clamp(min=0) * (lam1 - lam0) / gap
        u = torch.minimum(torch.maximum(u_nom + lam_star[:, None] * a_hat, lo), hi)
        u = torch.where(any_hit[:, None], u, vertex)  # rounding kept phi just below b
        u = torch.where(done[:, None], u0, u)
    return u, feasible
