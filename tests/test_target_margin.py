"""``target_margin``: the value aims at the target shrunk by a margin; episodes are scored
by the target itself.

The truth is the definition: a box's L-infinity signed distance minus ``m`` is the signed
distance of the box with every face moved in by ``m``, so the value of a problem with a
margin is the value of the same problem with that smaller box, solved separately.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from deepra.config import problem_config
from deepra.envs.batch import EnvBatch
from deepra.envs.cartpole_env import CartpoleSwingupEnv
from deepra.grid import Grid, SolverSettings, solve
from deepra.grid.io import config_hash
from deepra.problem import problem_from_config, problem_key

WALL = {"type": "complement", "set": {"type": "box", "lo": [-1.0, None], "hi": [1.0, None]}}


def _di(half: tuple[float, float] = (0.5, 0.4), **extra) -> dict:
    """The double integrator's reach-avoid problem: the target ``|x| <= half``."""
    return {
        "dynamics": {"_target_": "deepra.dynamics.DoubleIntegrator", "u_max": 1.0},
        "target": {"type": "box", "lo": [-half[0], -half[1]], "hi": list(half)},
        "failure": WALL,
        "horizon": 0.6,
        "mode": "set",
        **extra,
    }


@pytest.mark.parametrize("mode", ["set", "tube"])
def test_a_margin_solves_the_problem_of_the_shrunk_target(mode):
    m = 0.1
    margin = problem_from_config(_di(target_margin=m, mode=mode))
    shrunk = problem_from_config(_di((0.5 - m, 0.4 - m), mode=mode))
    grid = Grid.from_bounds([-1.5, -1.0], [1.5, 1.0], [61, 41])
    fast = SolverSettings(compile=False, dtype="float64", device="cpu")
    a = solve(margin, grid, [-0.6, -0.3, 0.0], fast, progress=False)
    b = solve(shrunk, grid, [-0.6, -0.3, 0.0], fast, progress=False)
    x = grid.states().reshape(-1, 2)
    for t in (-0.6, -0.3, 0.0):
        torch.testing.assert_close(a.value(x, t), b.value(x, t), rtol=0, atol=1e-12)
    # and it is a real change: the margin's safe set is strictly smaller
    plain = solve(problem_from_config(_di(mode=mode)), grid, [-0.6, 0.0], fast, progress=False)
    assert (a.value(x, -0.6) >= 0).sum() < (plain.value(x, -0.6) >= 0).sum()


def test_the_band_inside_the_target_is_scored_in_the_target_but_outside_the_value():
    band = torch.tensor([[0.45, 0.0], [0.0, 0.35]], dtype=torch.float64)  # within 0.1 of a face
    p = problem_from_config(_di(target_margin=0.1))
    assert p.in_target(band).all()
    assert (p.target_function(band) < 0).all()
    assert (p.terminal_value(band) < 0).all()


def test_the_env_and_its_batch_score_the_real_target():
    cfg = {**problem_config("cartpole"), "target_margin": 0.05}
    problem = problem_from_config(cfg)
    near_edge = [-1.08, np.pi, 0.0, 0.0]  # 0.02 inside x >= -1.1: in the margin's band
    x = torch.tensor([near_edge], dtype=torch.float64)
    assert problem.in_target(x).item() and problem.target_function(x).item() < 0
    env = CartpoleSwingupEnv(problem=cfg)
    _, info = env.reset(seed=0, options={"state": near_edge})
    assert info["in_target"] and info["l"] > 0
    batch = EnvBatch(env, 1)
    batch.reset(np.array([near_edge]))
    step = batch.step(np.zeros((1, 1)))
    assert step.in_target.tolist() == [True]
    env.close()


def test_a_zero_margin_keeps_the_cache_key_and_a_margin_changes_it():
    base = _di()
    assert problem_key({**base, "target_margin": 0.0}) == problem_key(base)
    assert problem_key({**base, "target_margin": 0}) == problem_key(base)
    assert "target_margin" not in problem_from_config(base).to_config()
    p = problem_from_config({**base, "target_margin": 0.02})
    assert p.to_config()["target_margin"] == 0.02
    assert problem_from_config(p.to_config()).target_margin == 0.02
    grid = Grid.from_bounds([-1.5, -1.0], [1.5, 1.0], [61, 41])
    times, settings = [-0.6, 0.0], SolverSettings()

    def key(problem):
        return config_hash(problem, grid, times, settings)

    assert key({**base, "target_margin": 0.0}) == key(base)
    assert key(p) != key(base)


@pytest.mark.parametrize(
    ("margin", "message"),
    [
        (-0.01, "finite and >= 0"),
        (float("nan"), "finite and >= 0"),
        ("abc", "must be a number"),
        (True, "must be a number"),
    ],
)
def test_a_bad_margin_is_named(margin, message):
    with pytest.raises(ValueError, match=f"target_margin.*{message}"):
        problem_from_config(_di(target_margin=margin))


def test_nothing_is_in_the_target_of_an_avoid_problem_without_one():
    p = problem_from_config({**_di(), "mode": "avoid", "target": None})
    assert p.in_target(torch.zeros(3, 2, dtype=torch.float64)).tolist() == [False] * 3
