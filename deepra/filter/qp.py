"""The filter's one-constraint QP: ``min |u - u_nom|^2`` over a box subject to ``a . u >= b``.

Solvers that must agree: an exact closed form for one problem (:func:`solve_box_halfspace`,
in plain floats for one input :func:`solve_interval`), the same walk vectorised over a batch
in torch (:func:`solve_box_halfspace_batch`) and a cvxpy problem built once with parameters
(:class:`CvxpyBoxQP`). The per-problem solvers work on plain numpy arrays so that the
per-step cost stays small.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

Array = NDArray[np.float64]


@dataclass(frozen=True)
class QPSolution:
    """The minimiser (``None`` when there is none) and a short status string."""

    u: Array | None
    status: str  # "optimal", "infeasible", or the solver's own status / error

    @property
    def ok(self) -> bool:
        return self.u is not None


def box_argmax(a: Array | Tensor, lo: Array | Tensor, hi: Array | Tensor) -> Array | Tensor:
    """The box vertex maximising ``a . u`` (the centre on coordinates where ``a_i = 0``), row
    by row; numpy arrays or tensors."""
    xp = torch if isinstance(a, Tensor) else np
    return xp.where(a > 0, hi, xp.where(a < 0, lo, (lo + hi) / 2))


def vertex_1d(a: float, lo: float, hi: float) -> float:
    """:func:`box_argmax` for one input in plain floats (NaN compares false: the centre)."""
    return hi if a > 0 else lo if a < 0 else (lo + hi) / 2


def solve_interval(u_nom: float, a: float, b: float, lo: float, hi: float) -> Array | None:
    """:func:`solve_box_halfspace` for one input in plain floats (numpy costs ~10 us per call
    here, the filter's per-step budget): the projection, or ``None`` if infeasible."""
    u0 = min(max(u_nom, lo), hi)
    if a * u0 >= b:
        return np.array([u0])
    if a * vertex_1d(a, lo, hi) < b:
        return None
    return np.array([min(max(b / a, lo), hi)])


def solve_box_halfspace(u_nom: Array, a: Array, b: float, lo: Array, hi: Array) -> QPSolution:
    """Exact projection of ``u_nom`` onto ``{lo <= u <= hi, a . u >= b}``.

    KKT: ``u(lam) = clip(u_nom + lam a, lo, hi)`` with the smallest ``lam >= 0`` such that
    ``a . u(lam) >= b``. ``phi(lam) = a . u(lam)`` is nondecreasing and piecewise linear with
    kinks where a coordinate reaches its bound, so the root is found exactly by walking the
    sorted kinks and interpolating linearly on the segment that crosses ``b``.
    """
    u0 = np.clip(u_nom, lo, hi)
    if a @ u0 >= b:
        return QPSolution(u0, "optimal")
    if a @ box_argmax(a, lo, hi) < b:
        return QPSolution(None, "infeasible")
    if a.size == 1:  # one input: the constraint is a half-line, clip onto it
        with np.errstate(over="ignore", under="ignore"):
            u = np.clip(np.array([b / a[0]]), lo, hi)
        return QPSolution(u, "optimal")
    # Scale so that max |a_i| = 1 (the same multiplier path, reparametrised) and drop
    # coordinates whose share of a.u is below 1e-300: their kinks would overflow to inf.
    scale = float(np.max(np.abs(a)))
    a_hat = np.where(np.abs(a) >= 1e-300 * scale, a / scale, 0.0)
    nz = a_hat != 0
    kinks = np.concatenate([(lo - u_nom)[nz] / a_hat[nz], (hi - u_nom)[nz] / a_hat[nz]])
    kinks = np.unique(kinks[kinks > 0])
    lam_prev, phi_prev = 0.0, float(a @ u0)
    for lam in kinks:
        phi = float(a @ np.clip(u_nom + lam * a_hat, lo, hi))
        if phi >= b:
            # phi is linear on [lam_prev, lam]; interpolate to the exact crossing.
            lam_star = lam_prev + (b - phi_prev) * (lam - lam_prev) / (phi - phi_prev)
            u = np.clip(u_nom + lam_star * a_hat, lo, hi)
            return QPSolution(u, "optimal")
        lam_prev, phi_prev = lam, phi
    # Reached only when rounding (or a dropped coordinate) keeps phi just below b even at
    # the maximising vertex, which passed the test above: return that vertex.
    return QPSolution(box_argmax(a, lo, hi), "optimal")


class CvxpyBoxQP:
    """The same QP as a cvxpy problem built once; each solve only sets parameter values.

    ``exact_fallback``: when the solver fails without proving the QP infeasible, answer with
    :func:`solve_box_halfspace` (the status says so); ``False`` returns the failure, as the
    cross-checks against the closed form need."""

    def __init__(
        self,
        lo: Array,
        hi: Array,
        solver: str = "OSQP",
        solver_options: dict | None = None,
        check_tol: float = 1e-4,
        exact_fallback: bool = True,
    ) -> None:
        self.check_tol = check_tol
        self.exact_fallback = exact_fallback
        self.lo = np.asarray(lo, dtype=np.float64)
        self.hi = np.asarray(hi, dtype=np.float64)
        m = self.lo.size
        self.solver = solver
        self.solver_options = dict(solver_options or {})
        self.u = cp.Variable(m)
        self.u_nom = cp.Parameter(m)
        self.a = cp.Parameter(m)
        self.b = cp.Parameter()
        constraints = [self.u >= self.lo, self.u <= self.hi, self.a @ self.u >= self.b]
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(self.u - self.u_nom)), constraints)
        if not self.problem.is_dpp():  # otherwise every solve would recompile the problem
            raise RuntimeError("the filter QP is not DPP")

    def solve(self, u_nom: Array, a: Array, b: float) -> QPSolution:
        sol = self._solve(u_nom, a, b, self.solver_options)
        # Clarabel 0.11 cycles to its iteration limit on some easy instances with its
        # equilibration on (tests/filter: one found by hypothesis); one retry without it
        # solves them. Not for a proven infeasible QP, and only when the user left the
        # setting alone.
        if (
            not sol.ok
            and self.solver == "CLARABEL"
            and "equilibrate_enable" not in self.solver_options
            and sol.status not in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)
        ):
            retry = self._solve(u_nom, a, b, {**self.solver_options, "equilibrate_enable": False})
            if retry.ok:
                return QPSolution(retry.u, f"{retry.status} (retried without equilibration)")
        # A solver that fails on a QP it did not prove infeasible (Clarabel with tight
        # tolerances errored on u_nom = 0.0625, a = -0.125, b = -0.015625 in [0, 2], where
        # u_nom itself is the answer) falls back on the exact projection: it is this QP.
        if (
            not sol.ok
            and self.exact_fallback
            and sol.status not in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)
        ):
            exact = solve_box_halfspace(
                np.asarray(u_nom, dtype=np.float64), np.asarray(a, dtype=np.float64),
                float(b), self.lo, self.hi,
            )  # fmt: skip
            return QPSolution(exact.u, f"{exact.status} (closed form after {sol.status})")
        return sol

    def _solve(self, u_nom: Array, a: Array, b: float, solver_options: dict) -> QPSolution:
        a = np.asarray(a, dtype=np.float64)
        self.u_nom.value = np.asarray(u_nom, dtype=np.float64)
        self.a.value = a
        self.b.value = float(b)
        try:
            # warm_start=False: on a warm start cvxpy 1.9 updates the cached OSQP 1.x solver
            # in place; OSQP rejected some updates ("Problem data validation", seen in the
            # property tests and kept as a regression test) and cvxpy then returned the
            # previous problem's solution with status "optimal". A fresh OSQP setup per
            # call is still cheap, and the DPP canonicalisation is reused either way.
            options = {"warm_start": False, **solver_options}
            self.problem.solve(solver=self.solver, **options)
        except cp.error.SolverError as e:
            return QPSolution(None, f"solver error: {e}")
        status = self.problem.status
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self.u.value is None:
            return QPSolution(None, str(status))
        # Solvers meet the box only to their tolerance; the box is a hard actuator limit.
        u = np.clip(self.u.value, self.lo, self.hi)
        # Defence against a solver answering some other problem: a gross violation of the
        # constraint is a failure, not an answer (iterative solvers miss by ~eps, no more).
        if a @ u < b - self.check_tol * (1 + abs(b)):
            return QPSolution(None, f"solver answer violates the constraint ({status})")
        return QPSolution(u, str(status))


def solve_box_halfspace_batch(
    u_nom: Tensor, a: Tensor, b: Tensor, lo: Tensor, hi: Tensor
) -> tuple[Tensor, Tensor]:
    """Row-wise :func:`solve_box_halfspace` (``(B, m)`` tensors, ``b (B,)``): the projection
    and whether it exists.

    The multiplier walk of the scalar version, vectorised: ``phi(lam) = a . clip(u_nom +
    lam a)`` is evaluated at every row's sorted kinks at once, and the segment that crosses
    ``b`` is interpolated linearly (exact, since ``phi`` is piecewise linear).
    """
    u0 = torch.minimum(torch.maximum(u_nom, lo), hi)
    vertex = box_argmax(a, lo, hi)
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
