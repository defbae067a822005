"""A system written by a user, in a module deepra has never heard of, goes everywhere.

The class is named by import path (``_target_``), files record it that way, and a fresh
process reloads a network and a grid artifact of it with nothing registered.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from deepra.dynamics import ControlAffineDynamics, DoubleIntegrator
from deepra.grid import Grid, SolverSettings, solve
from deepra.grid.io import ArtifactError, config_hash, load, save
from deepra.neural import recipe
from deepra.neural.value import CheckpointError, NeuralValue, build_network, save_network
from deepra.problem import (
    ReachAvoidProblem,
    dynamics_from_config,
    problem_from_config,
    problem_key,
)
from deepra.sets import Box

MODULE = "my_lab_systems"
SOURCE = textwrap.dedent(
    '''
    from deepra.dynamics import ControlAffineDynamics, xp


    class DampedCart(ControlAffineDynamics):
        """xdot = v, vdot = -c v + u: a user's own system."""

        state_names = ("x", "v")

        def __init__(self, damping=0.5, u_max=1.0):
            super().__init__([-u_max], [u_max])
            self.c = damping

        def f0(self, x):
            ns = xp(x)
            return ns.stack([x[..., 1], -self.c * x[..., 1]], dim=-1)

        def G(self, x):
            ns = xp(x)
            z, o = ns.zeros_like(x[..., 0]), ns.ones_like(x[..., 0])
            return ns.stack([z, o], dim=-1)[..., None]
    '''
)
PROBLEM = {
    "name": "damped_cart",
    "dynamics": {"_target_": f"{MODULE}.DampedCart", "damping": 0.3},
    "target": {"type": "box", "lo": [-0.2, -0.2], "hi": [0.2, 0.2]},
    "failure": {
        "type": "complement",
        "set": {"type": "box", "lo": [-1.0, None], "hi": [1.0, None]},
    },
    "horizon": 1.0,
    "mode": "tube",
    "grid": {"lo": [-1.5, -2.0], "hi": [1.5, 2.0], "shape": [31, 31]},
}


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """The user's module on the path of this process (and of its children)."""
    (tmp_path / f"{MODULE}.py").write_text(SOURCE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    yield tmp_path
    sys.modules.pop(MODULE, None)


def test_target_names_a_users_class(user_module):
    problem = problem_from_config(PROBLEM)
    assert type(problem.dynamics).__name__ == "DampedCart" and problem.dynamics.c == 0.3
    # only the arguments given are recorded, so the class's defaults stay its own
    assert problem.dynamics.to_config() == {"_target_": f"{MODULE}.DampedCart", "damping": 0.3}
    assert problem.to_config()["dynamics"] == PROBLEM["dynamics"]


def test_a_problem_built_in_python_has_a_config_that_rebuilds_it(user_module):
    from my_lab_systems import DampedCart

    problem = ReachAvoidProblem(
        dynamics=DampedCart(damping=0.7, u_max=2.0),
        target=Box((-0.2, -0.2), (0.2, 0.2)),
        failure=~Box((-1.0, None), (1.0, None)),
        horizon=1.5,
    )
    cfg = problem.to_config()
    assert cfg["dynamics"] == {"_target_": f"{MODULE}.DampedCart", "damping": 0.7, "u_max": 2.0}
    again = problem_from_config(json.loads(json.dumps(cfg)))  # plain data, through JSON
    x = torch.tensor([[0.1, -0.3], [0.9, 1.2], [-1.2, 0.0]], dtype=torch.float64)
    torch.testing.assert_close(again.terminal_value(x), problem.terminal_value(x))
    torch.testing.assert_close(again.dynamics.f0(x), problem.dynamics.f0(x))
    assert again.dynamics.u_hi.tolist() == [2.0]


def test_short_names_and_import_paths_are_one_problem():
    short = {"name": "double_integrator", "u_max": 1.0, "disturbance": 0.1}
    long = {"_target_": "deepra.dynamics.DoubleIntegrator", "u_max": 1.0, "disturbance": 0.1}
    base = {k: v for k, v in PROBLEM.items() if k not in ("dynamics", "name")}
    assert problem_key({**base, "dynamics": short}) == problem_key({**base, "dynamics": long})
    grid = Grid.from_config(PROBLEM["grid"])
    settings = SolverSettings(compile=False, dtype="float64", device="cpu")
    h1 = config_hash({**base, "dynamics": short}, grid, [-1.0, 0.0], settings)
    h2 = config_hash({**base, "dynamics": long}, grid, [-1.0, 0.0], settings)
    assert h1 == h2  # the cache entries solved before _target_ are found again
    assert isinstance(dynamics_from_config(long), DoubleIntegrator)
    assert "pkg.mod:Class" not in long  # (the colon form is tested below)
    colon = dynamics_from_config({"_target_": "deepra.dynamics:DoubleIntegrator"})
    assert isinstance(colon, DoubleIntegrator)


@pytest.mark.parametrize(
    ("dynamics", "message"),
    [
        ({"_target_": "no_such_pkg_xyz.Model"}, "no_such_pkg_xyz.Model"),
        ({"_target_": "deepra.dynamics.NoSuchSystem"}, "has no 'NoSuchSystem'"),
        ({"_target_": "deepra.sets.Box"}, "not a subclass of ControlAffineDynamics"),
        ({"_target_": "deepra.dynamics.CartPole", "name": "cartpole"}, "not both"),
        ({"name": "my_system"}, "_target_"),
        ({"_target_": "deepra.dynamics.DoubleIntegrator", "mass": 1}, "unknown key"),
    ],
)
def test_bad_dynamics_nodes_name_the_problem(dynamics, message):
    with pytest.raises(ValueError, match=message):
        problem_from_config({**PROBLEM, "dynamics": dynamics})


def test_parameters_that_are_not_data_are_refused():
    class Odd(ControlAffineDynamics):
        state_names = ("x",)

        def __init__(self, law):
            super().__init__([-1.0], [1.0])
            self.law = law

    with pytest.raises(ValueError, match="parameter 'law'.*not plain data"):
        Odd(law=object()).to_config()


RELOAD = textwrap.dedent(
    """
    import json, sys, torch
    from deepra.grid.io import load
    from deepra.neural.value import NeuralValue
    x = torch.tensor([[0.1, -0.3], [0.9, 1.2]], dtype=torch.float64)
    grid = load(sys.argv[1])
    net = NeuralValue.load(sys.argv[2])
    print(json.dumps({
        "dynamics": type(grid.problem.dynamics).__module__,
        "grid": grid.value(x, -0.5).tolist(),
        "net": net.value(x, -0.5).tolist(),
    }))
    """
)


def _reload(*paths: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", RELOAD, *map(str, paths)],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_saved_files_reload_in_a_fresh_process_without_registering(user_module, tmp_path):
    problem = problem_from_config(PROBLEM)
    grid = Grid.from_config(PROBLEM["grid"], problem.dynamics.periodic_dims)
    value = solve(
        problem,
        grid,
        [-1.0, -0.5, 0.0],
        SolverSettings(compile=False, dtype="float64", device="cpu"),
        progress=False,
    )
    grid_file = save(value, tmp_path / "grid.pt")
    net = build_network(PROBLEM, recipe("small", model={"width": 8, "depth": 2}).model)
    net_file = save_network(net, PROBLEM, tmp_path / "net.pt")
    stored = torch.load(net_file, weights_only=True)["problem"]["dynamics"]
    assert stored["_target_"] == f"{MODULE}.DampedCart"

    out = _reload(grid_file, net_file)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    x = torch.tensor([[0.1, -0.3], [0.9, 1.2]], dtype=torch.float64)
    assert got["dynamics"] == MODULE
    torch.testing.assert_close(
        torch.tensor(got["grid"], dtype=torch.float64), value.value(x, -0.5).double()
    )
    mine = NeuralValue(net.double()).value(x, -0.5)
    torch.testing.assert_close(torch.tensor(got["net"], dtype=mine.dtype), mine)

    # without the user's module on the path, the error names the class it cannot import
    sys.modules.pop(MODULE, None)
    (user_module / f"{MODULE}.py").rename(user_module / "elsewhere.py")
    with pytest.raises(ArtifactError, match=f"{MODULE}.DampedCart"):
        load(grid_file)
    with pytest.raises(CheckpointError, match=f"{MODULE}.DampedCart"):
        NeuralValue.load(net_file)
