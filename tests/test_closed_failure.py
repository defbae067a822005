"""A closed failure set: a state exactly on a failure face is a failure, not safe.

The truth is the definition: with ``failure_closed`` every state with ``s_F(x) >= 0`` has
``g(x) < 0``, so it lies outside ``{V >= 0}`` at every time; without it (the authors'
convention) a face is ``g = 0`` and counts as safe.
"""

from __future__ import annotations

import torch

from deepra.config import problem_config
from deepra.envs.cartpole_env import CartpoleSwingupEnv
from deepra.grid import Grid, SolverSettings, solve
from deepra.problem import problem_from_config

WALL = {"type": "complement", "set": {"type": "box", "lo": [-1.0, None], "hi": [1.0, None]}}
DI = {
    "dynamics": {"_target_": "deepra.dynamics.DoubleIntegrator", "u_max": 1.0},
    "failure": WALL,
    "horizon": 0.5,
    "mode": "avoid",
}


def test_a_face_is_safe_when_open_and_a_failure_when_closed():
    opened = problem_from_config(DI)
    closed = problem_from_config({**DI, "failure_closed": True})
    x = torch.tensor([[1.0, 0.0], [-1.0, 0.3], [0.999, 0.0], [1.001, 0.0]], dtype=torch.float64)
    g_open, g_closed = opened.safety_function(x), closed.safety_function(x)
    assert g_open[:2].tolist() == [0.0, 0.0]  # the faces: safe, as the authors had it
    assert (g_closed[:2] < 0).all()  # ... and failures when closed
    # away from the faces nothing changes beyond one ulp
    torch.testing.assert_close(g_closed[2:], g_open[2:], rtol=0, atol=1e-15)
    assert closed.to_config()["failure_closed"] is True
    assert "failure_closed" not in opened.to_config()  # older configs keep their cache keys


def test_the_grid_value_leaves_closed_faces_out_of_the_safe_set():
    grid = Grid.from_bounds([-1.5, -1.0], [1.5, 1.0], [31, 21])  # nodes on x = +-1 exactly
    faces = grid.states()[[5, 25]]  # x = -1 and x = +1, every v
    assert torch.allclose(faces[..., 0].abs(), torch.ones(()).double())
    fast = SolverSettings(compile=False, dtype="float64", device="cpu")
    for closed, in_safe_set in ((False, True), (True, False)):
        problem = problem_from_config({**DI, "failure_closed": closed})
        value = solve(problem, grid, [-0.5, 0.0], fast, progress=False)
        at_deadline = value.value(faces.reshape(-1, 2), 0.0)
        assert bool((at_deadline >= 0).all()) is in_safe_set
        if closed:  # V <= g < 0 on the faces at every time, not only at the deadline
            assert (value.value(faces.reshape(-1, 2), -0.5) < 0).all()


def test_the_env_flags_a_state_on_the_rail_limit_when_closed():
    cfg = problem_config("cartpole")
    on_face = [1.5, 0.0, 0.0, 0.0]  # |x| = 1.5 exactly: the failure set's face
    for closed in (False, True):
        env = CartpoleSwingupEnv(problem={**cfg, "failure_closed": closed})
        _, info = env.reset(seed=0, options={"state": on_face})
        assert info["unsafe"] is closed
        env.close()
