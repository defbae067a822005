"""Backward-in-time grid solver for the reach-avoid variational inequalities.

One way to call it: ``solve(problem, grid, times, settings) -> GridValue``.

Scheme: upwind derivatives (``deepra.grid.upwind``) along each axis, Lax-Friedrichs numerical
Hamiltonian ``H((p- + p+)/2) + sum_i alpha_i (p+_i - p-_i) / 2`` (written for the time-to-go
``tau = -t``, in which ``V_tau = H``), TVD Runge-Kutta in time with the CFL step, and after
every full step the obstacle projection of the problem's mode (``min(max(V, l), g)`` for the
tube). This is the discretisation hj_reachability uses, so the two can be compared node by
node.

Speed: the dynamics are time-invariant and affine, so every coefficient of the Hamiltonian
(``f0``, ``G``, ``D`` entries, the dissipation bounds, the metric of stretched axes) is
evaluated once on the grid and stored with only the axes it varies along (``xdot`` is a
1-D vector, not a 4-D field). The whole right-hand side is one pure function of ``V`` that
``torch.compile`` fuses into a few loops; eager torch runs the same code when compiling is
off or unavailable.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import torch
from torch import Tensor

from deepra.compiling import compile_or_eager
from deepra.grid.grid import Grid
from deepra.grid.upwind import SCHEMES
from deepra.grid.value import GridValue
from deepra.problem import ReachAvoidProblem

INTEGRATORS = ("rk1", "rk2", "rk3")
DISSIPATIONS = ("global", "local")


# Bump whenever a change alters the solutions the solver computes (scheme, dissipation, time
# stepping): cached grid values from other numerics are then solved again, never served.
# 1: the numerics since d2777c8 (plain WENO5 weights, float64 CFL step).
NUMERICS_VERSION = 1


@dataclass(frozen=True)
class SolverSettings:
    """How the grid PDE is discretised.

    ``dissipation``: ``"local"`` uses the per-node bound ``max_{u,d} |f_i(x, u, d)|``
    (which is what hj_reachability's ``global_lax_friedrichs`` evaluates for affine dynamics,
    since that bound does not depend on the costate); ``"global"`` uses its maximum over the
    whole grid (the classical, most dissipative choice).
    """

    scheme: str = "weno5"
    integrator: str = "rk3"
    dissipation: str = "local"
    cfl: float = 0.75
    dtype: str = "float32"
    device: str = "auto"
    compile: bool = True

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {self.scheme!r}; expected one of {sorted(SCHEMES)}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(
                f"unknown integrator {self.integrator!r}; expected one of {INTEGRATORS}"
            )
        if self.dissipation not in DISSIPATIONS:
            raise ValueError(
                f"unknown dissipation {self.dissipation!r}; expected one of {DISSIPATIONS}"
            )
        if not 0 < self.cfl <= 1:
            raise ValueError(f"cfl must be in (0, 1], got {self.cfl}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be float32 or float64, got {self.dtype!r}")

    @classmethod
    def with_accuracy(cls, accuracy: str, **kw) -> SolverSettings:
        """hj_reachability's presets: low, medium, high, very_high."""
        presets = {
            "low": ("upwind1", "rk1"),
            "medium": ("eno2", "rk2"),
            "high": ("weno3", "rk3"),
            "very_high": ("weno5", "rk3"),
        }
        if accuracy not in presets:
            raise ValueError(f"unknown accuracy {accuracy!r}; expected one of {sorted(presets)}")
        scheme, integrator = presets[accuracy]
        return cls(scheme=scheme, integrator=integrator, **kw)

    def torch_dtype(self) -> torch.dtype:
        return getattr(torch, self.dtype)

    def torch_device(self) -> torch.device:
        if self.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        return torch.device(self.device)

    def to_config(self) -> dict:
        d = asdict(self)
        d.pop("device")  # where it ran does not change the answer
        d.pop("compile")
        return d


def _reduce(field: Tensor) -> Tensor | float:
    """A grid field stored with only the axes it varies along (a float if constant)."""
    out = field
    for ax in range(field.ndim):
        first = out.narrow(ax, 0, 1)
        if torch.equal(out, first.expand_as(out)):
            out = first
    if out.numel() == 1:
        return float(out.reshape(()))
    return out.contiguous()


class _Plan:
    """Coefficients of the numerical Hamiltonian on one grid, reduced and cast once."""

    def __init__(self, problem: ReachAvoidProblem, grid: Grid, settings: SolverSettings) -> None:
        dyn = problem.dynamics
        if grid.ndim != dyn.state_dim:
            raise ValueError(f"grid is {grid.ndim}-D but {dyn!r} has {dyn.state_dim} states")
        missing = set(dyn.periodic_dims) - set(grid.periodic_dims)
        if missing:
            raise ValueError(
                f"state dims {sorted(missing)} are periodic in the dynamics but not in the grid"
            )
        dtype, device = settings.torch_dtype(), settings.torch_device()
        x = grid.states(torch.float64)  # built in float64 so the reduction test is exact
        self.periodic = [a.periodic for a in grid.axes]
        self.h = [a.spacing for a in grid.axes]
        self.scheme = SCHEMES[settings.scheme]
        n, m, k = dyn.state_dim, dyn.control_dim, dyn.disturbance_dim

        def cast(v: Tensor | float) -> Tensor | float:
            return v.to(dtype=dtype, device=device) if isinstance(v, Tensor) else v

        # 1 / metric per axis, broadcastable; 1.0 on uniform axes
        self.inv_metric: list[Tensor | float] = []
        for i, a in enumerate(grid.axes):
            if a.stretch:
                shape = [1] * n
                shape[i] = a.n
                self.inv_metric.append(cast((1 / a.metric(a.xi_nodes())).reshape(shape)))
            else:
                self.inv_metric.append(1.0)

        f0, G, Dm = dyn.f0(x), dyn.G(x), dyn.D(x)
        cu, ru = dyn.control_box(x)
        cd, rd = dyn.disturbance_box(x)
        self.f0 = [cast(_reduce(f0[..., i])) for i in range(n)]
        self.G = [[cast(_reduce(G[..., i, j])) for i in range(n)] for j in range(m)]
        self.Dm = [[cast(_reduce(Dm[..., i, j])) for i in range(n)] for j in range(k)]
        self.cu, self.ru = cu.tolist(), ru.tolist()
        self.cd, self.rd = cd.tolist(), rd.tolist()

        alpha = dyn.dissipation_bound(x)  # (*shape, n)
        if settings.dissipation == "global":
            alpha = alpha.amax(dim=tuple(range(n)), keepdim=True).expand_as(alpha)
        self.alpha = [cast(_reduce(alpha[..., i])) for i in range(n)]

        # CFL: the bound is time-invariant for these dynamics, so the step is computed once.
        rate = torch.zeros(grid.shape, dtype=torch.float64)
        for i, a in enumerate(grid.axes):
            local_h = (
                a.metric(a.xi_nodes()) * a.spacing
                if a.stretch
                else torch.tensor(a.spacing, dtype=torch.float64)
            )
            shape = [1] * n
            shape[i] = -1
            rate = rate + alpha[..., i] / local_h.reshape(shape if local_h.ndim else [1] * n)
        self.max_dt = settings.cfl / float(rate.max()) if float(rate.max()) > 0 else math.inf

        self.l = (
            cast(_reduce(problem.target_function(x))) if problem.mode.value != "avoid" else None
        )
        self.g = cast(_reduce(problem.safety_function(x)))
        self.v0 = problem.terminal_value(x).to(dtype=dtype, device=device).contiguous()
        self.problem = problem

    def rhs(self, v: Tensor) -> Tensor:
        """``dV/dtau``: the Lax-Friedrichs numerical Hamiltonian at every node."""
        grads_avg, diss = [], 0.0
        for i in range(v.ndim):
            left, right = self.scheme(v, i, self.h[i], self.periodic[i])
            left, right = left * self.inv_metric[i], right * self.inv_metric[i]
            grads_avg.append((left + right) / 2)
            diss = diss + self.alpha[i] * (right - left) / 2
        p = grads_avg
        ham = 0.0
        for i, c in enumerate(self.f0):
            if not (isinstance(c, float) and c == 0.0):
                ham = ham + p[i] * c
        for cols, centres, radii, sign in (
            (self.G, self.cu, self.ru, 1.0),
            (self.Dm, self.cd, self.rd, -1.0),
        ):
            for col, c, r in zip(cols, centres, radii, strict=True):
                s = 0.0
                for i, gij in enumerate(col):
                    if not (isinstance(gij, float) and gij == 0.0):
                        s = s + p[i] * gij
                if isinstance(s, float):
                    continue
                if c != 0.0:
                    ham = ham + s * c
                if r != 0.0:
                    ham = ham + sign * r * s.abs()
        return ham + diss

    def project(self, v: Tensor) -> Tensor:
        if self.l is not None and self.problem.mode.value == "tube":
            v = torch.maximum(v, self.l) if isinstance(self.l, Tensor) else v.clamp(min=self.l)
        return torch.minimum(v, self.g) if isinstance(self.g, Tensor) else v.clamp(max=self.g)


def _make_step(plan: _Plan, integrator: str):
    def step(v: Tensor, dt: Tensor) -> Tensor:
        v1 = v + dt * plan.rhs(v)
        if integrator == "rk1":
            return plan.project(v1)
        v2 = v1 + dt * plan.rhs(v1)
        if integrator == "rk2":
            return plan.project((v + v2) / 2)
        v_half = 0.75 * v + 0.25 * v2
        v3 = v_half + dt * plan.rhs(v_half)
        return plan.project(v / 3 + (2 / 3) * v3)

    return step


def _compiled(fn):
    """The step compiled as one graph, eager if compiling fails (:func:`compile_or_eager`)."""
    return compile_or_eager(fn, "solving", fullgraph=True)


def solve(
    problem: ReachAvoidProblem,
    grid: Grid,
    times: Sequence[float] | Tensor | None = None,
    settings: SolverSettings | None = None,
    progress: bool = True,
) -> GridValue:
    """Solve backward from ``t = 0`` to ``t = -horizon``; return the value at ``times``.

    ``times`` (defaults to 101 slices over ``[-horizon, 0]``) are the output times, all in
    ``[-horizon, 0]``; the integrator lands on each exactly.
    """
    settings = settings or SolverSettings()
    if times is None:
        times = torch.linspace(-problem.horizon, 0.0, 101, dtype=torch.float64)
    times = torch.as_tensor(times, dtype=torch.float64).reshape(-1)
    if times.numel() == 0 or not torch.isfinite(times).all():
        raise ValueError("times must be a non-empty list of finite numbers")
    if float(times.max()) > 1e-12 or float(times.min()) < -problem.horizon - 1e-9:
        raise ValueError(
            f"times must lie in [-horizon, 0] = [{-problem.horizon}, 0], got {times.tolist()}"
        )
    out_times = torch.unique(times)  # sorted ascending
    plan = _Plan(problem, grid, settings)
    step = _make_step(plan, settings.integrator)
    if settings.compile:
        step = _compiled(step)

    v = plan.v0
    dtype, device = v.dtype, v.device
    outputs: dict[int, Tensor] = {}
    t = 0.0  # current time; we march towards more negative t
    targets = sorted(out_times.tolist(), reverse=True)
    n_steps = 0
    t_start = _time.perf_counter()
    total = -targets[-1]
    bar = _progress(total, progress)
    try:
        for idx, target in enumerate(targets):
            while t - target > 1e-12:
                dt = min(plan.max_dt, t - target)
                v = step(v, torch.tensor(dt, dtype=dtype, device=device))
                t = target if t - dt - target <= 1e-12 else t - dt
                n_steps += 1
                if bar is not None:
                    bar.update(min(-t, total) - bar.n)
            if not torch.isfinite(v).all():
                raise FloatingPointError(f"grid solve produced non-finite values by t = {t:.4g}")
            outputs[idx] = v.detach().to("cpu", copy=True)
    finally:
        if bar is not None:
            bar.close()
    elapsed = _time.perf_counter() - t_start
    values = torch.stack([outputs[i] for i in range(len(targets))][::-1])
    return GridValue(
        grid=grid,
        times=torch.tensor(targets[::-1], dtype=torch.float64),
        values=values,
        problem=problem,
        metadata={
            "solver": settings.to_config(),
            "steps": n_steps,
            "max_dt": plan.max_dt,
            "solve_seconds": elapsed,
            "device": str(device),
        },
    )


def _progress(total: float, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        unit="sim s",
        desc="HJ solve",
        bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}]",
    )
