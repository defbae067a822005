"""DeepReach's Air3D as a user's system (``experiments/my_systems.py``, ``conf/problem/air3d.yaml``),
against hj_reachability's own ``Air3d``: the dynamics, and the avoid-only grid solve on a
coarse grid with the same scheme."""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import numpy as np
import pytest
import torch

jax.config.update("jax_enable_x64", True)

import hj_reachability as hj  # noqa: E402

from deepra.config import problem_config  # noqa: E402
from deepra.crosscheck import hj_solve  # noqa: E402
from deepra.grid import Grid, SolverSettings, solve  # noqa: E402
from deepra.problem import ReachAvoidProblem, problem_from_config  # noqa: E402
from deepra.sets import Ball  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def air3d():
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        yield problem_from_config(problem_config("air3d"))
    finally:
        sys.path.remove(str(ROOT / "experiments"))


def hj_air3d(v=0.6, w=3.0):
    return hj.systems.Air3d(v, v, w, w, control_mode="max", disturbance_mode="min")


def test_the_config_is_deepreachs_example(air3d):
    d = air3d.dynamics
    assert type(d).__name__ == "Air3D" and (d.velocity, d.omega_max) == (0.6, 3.0)
    assert d.periodic_dims == (2,) and air3d.mode.value == "avoid" and air3d.target is None
    assert air3d.failure == Ball((0, 1), (0.0, 0.0), 0.25) and air3d.horizon == 1.0
    # g: the distance to the collision disc, whatever the heading
    x = torch.tensor([[0.0, 0.0, 1.0], [0.25, 0.0, -2.0], [0.6, -0.8, 3.0]], dtype=torch.float64)
    torch.testing.assert_close(
        air3d.safety_function(x), torch.tensor([-0.25, 0.0, 0.75], dtype=torch.float64)
    )


def test_dynamics_match_hj_reachability(air3d):
    rng = np.random.default_rng(0)
    x = rng.uniform([-1, -1, -np.pi], [1, 1, np.pi], (200, 3))
    u = rng.uniform(-3, 3, (200, 1))
    d = rng.uniform(-3, 3, (200, 1))
    ref = hj_air3d()
    want = np.stack([np.asarray(ref(xi, ui, di, 0.0)) for xi, ui, di in zip(x, u, d, strict=True)])
    got = air3d.dynamics.f(torch.tensor(x), torch.tensor(u), torch.tensor(d)).numpy()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # the Hamiltonian's optimal inputs: the evader maximises, the pursuer minimises
    p = torch.tensor(rng.standard_normal((200, 3)))
    h = air3d.dynamics.hamiltonian(torch.tensor(x), p).numpy()
    h_ref = [float(ref.hamiltonian(xi, 0.0, 0.0, pi)) for xi, pi in zip(x, p.numpy(), strict=True)]
    np.testing.assert_allclose(h, h_ref, rtol=0, atol=1e-12)


def test_grid_solve_matches_hj_reachability(air3d):
    """A 31^3 grid over 0.5 s (the full 101^3 over 1 s is experiments/solve_grid.py's)."""
    grid = Grid.from_bounds([-1.0, -1.0, -np.pi], [1.0, 1.0, np.pi], [31] * 3, periodic_dims=(2,))
    prob = ReachAvoidProblem(air3d.dynamics, None, air3d.failure, 0.5, "avoid")
    times = [-0.5, 0.0]
    ref = hj_solve(prob, grid, hj_air3d(), times)
    settings = SolverSettings.with_accuracy(
        "very_high", compile=False, dtype="float64", device="cpu"
    )
    ours = solve(prob, grid, times, settings, progress=False).values.numpy()
    unsafe = (ref[0] < 0).mean()
    disc = np.pi * 0.25**2 / 4  # the collision disc's share of the box
    assert unsafe > 1.3 * disc  # the BRT grew past the disc (7.6 % of the box against 4.9 %)
    assert ((ours[0] >= 0) == (ref[0] >= 0)).mean() >= 0.999
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-6)
