"""Independent reference solves with hj_reachability (the ``test`` extra: jax + hj-reachability).

The systems here are written again in JAX from docs/reference.md's equations, not wrapped from
``deepra.dynamics``, so a cross-check compares two implementations of the same math. The
tests and ``benchmarks/grid_solver.py`` both use them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

try:
    import hj_reachability as hj
    import jax.numpy as jnp
except ImportError as e:  # pragma: no cover - only without the test extra
    raise ImportError("deepra.crosscheck needs the test extra: pip install 'deepra[test]'") from e

from deepra.grid.grid import Grid
from deepra.problem import ReachAvoidProblem


class HJDoubleIntegrator(hj.ControlAndDisturbanceAffineDynamics):
    """``xdot = v, vdot = u + d``, ``|u| <= u_max``, ``|d| <= d_max``."""

    def __init__(self, u_max: float = 1.0, d_max: float = 0.0):
        super().__init__(
            "max",
            "min",
            hj.sets.Box(jnp.array([-u_max]), jnp.array([u_max])),
            hj.sets.Box(jnp.array([-d_max]), jnp.array([d_max])),
        )

    def open_loop_dynamics(self, state, time):
        return jnp.array([state[1], 0.0])

    def control_jacobian(self, state, time):
        return jnp.array([[0.0], [1.0]])

    def disturbance_jacobian(self, state, time):
        return jnp.array([[0.0], [1.0]])


class HJCartPole(hj.ControlAndDisturbanceAffineDynamics):
    """docs/reference.md's tip-mass cartpole, ``u in [-1, 1]``, additive box disturbance."""

    def __init__(
        self,
        cart_mass: float = 1.0,
        pole_mass: float = 0.1,
        pole_length: float = 1.0,
        gravity: float = 9.81,
        gear: float = 10.0,
        disturbance: Sequence[float] = (0.02, 0.02, 0.05, 0.05),
    ):
        self.M, self.m, self.l, self.g, self.gear = cart_mass, pole_mass, pole_length, gravity, gear
        dbar = jnp.asarray(np.asarray(disturbance, dtype=float))
        super().__init__(
            "max",
            "min",
            hj.sets.Box(jnp.array([-1.0]), jnp.array([1.0])),
            hj.sets.Box(-dbar, dbar),
        )

    def open_loop_dynamics(self, state, time):
        _, th, xd, thd = state
        s, c = jnp.sin(th), jnp.cos(th)
        den = self.M + self.m * s**2
        xdd = self.m * s * (self.l * thd**2 - self.g * c) / den
        thdd = ((self.M + self.m) * self.g * s - self.m * self.l * thd**2 * s * c) / (self.l * den)
        return jnp.array([xd, thd, xdd, thdd])

    def control_jacobian(self, state, time):
        s, c = jnp.sin(state[1]), jnp.cos(state[1])
        den = self.M + self.m * s**2
        return jnp.array([[0.0], [0.0], [self.gear / den], [-self.gear * c / (self.l * den)]])

    def disturbance_jacobian(self, state, time):
        return jnp.eye(4)


def hj_solve(
    problem: ReachAvoidProblem,
    grid: Grid,
    hj_dynamics: hj.Dynamics,
    times: Sequence[float],
    accuracy: str = "very_high",
    dtype=np.float64,
) -> np.ndarray:
    """Solve ``problem`` with hj_reachability on ``grid``; values at ascending ``times``.

    Only the initial values and obstacles come from deepra (its sets, evaluated on the
    nodes); the PDE, the scheme and the time stepping are hj_reachability's own.
    """
    if any(a.stretch for a in grid.axes):
        raise ValueError(
            "hj_reachability grids are uniform; a stretched grid cannot be cross-checked"
        )
    X = grid.states(torch.float64)
    domain = hj.sets.Box(jnp.array(grid.lo), jnp.array(grid.hi))
    hgrid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        domain, grid.shape, periodic_dims=grid.periodic_dims
    )
    if not np.allclose(np.asarray(hgrid.states), X.numpy(), atol=1e-6):
        raise AssertionError("deepra and hj_reachability place the grid nodes differently")
    g = jnp.asarray(problem.safety_function(X).numpy().astype(dtype))
    if problem.mode.value == "avoid":
        v0, post = g, (lambda t, v: jnp.minimum(v, g))
    else:
        l = jnp.asarray(problem.target_function(X).numpy().astype(dtype))
        v0 = jnp.minimum(l, g)
        if problem.mode.value == "tube":
            post = lambda t, v: jnp.minimum(jnp.maximum(v, l), g)  # noqa: E731
        else:
            post = lambda t, v: jnp.minimum(v, g)  # noqa: E731
    settings = hj.SolverSettings.with_accuracy(accuracy, value_postprocessor=post)
    hj_times = jnp.array(sorted(times, reverse=True))  # hj marches from t = 0 backwards
    out = hj.solve(settings, hj_dynamics, hgrid, hj_times, v0, progress_bar=False)
    return np.asarray(out)[::-1]  # ascending times, like GridValue
