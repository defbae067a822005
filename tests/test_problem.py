"""Reach-avoid problems: config reading (errors name the problem), modes, terminal values."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch
from reference import PAPER_FAILURE_CONFIG

from deepra.dynamics import CartPole, DoubleIntegrator
from deepra.problem import Mode, ReachAvoidProblem, dynamics_from_config, problem_from_config
from deepra.sets import Box, Complement

PI = math.pi

CARTPOLE = {
    "name": "cartpole_test",
    "dynamics": {"name": "cartpole", "disturbance": [0.02, 0.02, 0.05, 0.05]},
    "target": {
        "type": "box",
        "lo": [-1.1, "pi - 0.25", -0.1, -0.25],
        "hi": [-0.8, "pi + 0.25", 0.1, 0.25],
    },
    "failure": PAPER_FAILURE_CONFIG,
    "horizon": 10.0,
    "mode": "tube",
    "grid": {"lo": [-1.9, "-pi", -10, -10], "hi": [1.9, "pi", 10, 10], "shape": [51, 51, 51, 51]},
}


def cfg(**changes):
    c = copy.deepcopy(CARTPOLE)
    for k, v in changes.items():
        if v is None:
            c.pop(k, None)
        else:
            c[k] = v
    return c


def test_cartpole_config_builds_the_paper_problem():
    p = problem_from_config(CARTPOLE)
    assert isinstance(p.dynamics, CartPole) and p.mode is Mode.TUBE and p.horizon == 10.0
    assert p.dynamics.d_hi.tolist() == [0.02, 0.02, 0.05, 0.05]
    x = torch.tensor(
        [
            [-0.95, PI, 0.0, 0.0],  # at base: l = min(0.15, 0.25, 0.1, 0.25) = 0.1
            [-0.95, -PI + 0.05, 0.0, 0.0],  # base across the seam: theta margin 0.2 -> l = 0.1
            [0.0, 0.0, 0.0, 0.0],  # upright in the middle: safe, not at base
            [1.6, 0.0, 0.0, 0.0],  # off the track by 0.1
            [0.0, 3 * PI / 16, 0.0, 0.0],  # in the forbidden arc, PI/16 from its edges
        ],
        dtype=torch.float64,
    )
    l, g = p.target_function(x), p.safety_function(x)
    np.testing.assert_allclose(l[:2].numpy(), [0.1, 0.1], atol=1e-12)
    assert (l[2:] < 0).all()
    np.testing.assert_allclose(g[3:].numpy(), [-0.1, -PI / 16], atol=1e-12)
    # g at the origin: 1.5 from the track ends, PI/8 from the forbidden arc -> PI/8
    np.testing.assert_allclose(g[2].item(), PI / 8, atol=1e-12)
    torch.testing.assert_close(p.terminal_value(x), torch.minimum(l, g))
    # the grid and the name do not enter the problem's config (they are not part of the math)
    assert "grid" not in p.config and "name" not in p.config


def test_modes_terminal_value_and_projection():
    dyn = DoubleIntegrator()
    target = Box((0.0, None), (1.0, None))
    failure = Complement(Box((-2.0, None), (2.0, None)))
    x = torch.tensor([[0.5, 0.0], [1.5, 0.0], [-1.9, 0.0], [2.5, 0.0]], dtype=torch.float64)
    l = torch.tensor([0.5, -0.5, -1.9, -1.5], dtype=torch.float64)
    g = torch.tensor([1.5, 0.5, 0.1, -0.5], dtype=torch.float64)
    v = torch.tensor([-3.0, 0.2, 3.0, 0.0], dtype=torch.float64)
    tube = ReachAvoidProblem(dyn, target, failure, 1.0, "tube")
    torch.testing.assert_close(tube.target_function(x), l)
    torch.testing.assert_close(tube.safety_function(x), g)
    torch.testing.assert_close(tube.terminal_value(x), torch.minimum(l, g))
    torch.testing.assert_close(
        tube.project(v, l, g), torch.tensor([0.5, 0.2, 0.1, -0.5], dtype=torch.float64)
    )
    reach_set = ReachAvoidProblem(dyn, target, failure, 1.0, Mode.SET)
    torch.testing.assert_close(reach_set.terminal_value(x), torch.minimum(l, g))
    torch.testing.assert_close(
        reach_set.project(v, l, g), torch.tensor([-3.0, 0.2, 0.1, -0.5], dtype=torch.float64)
    )
    avoid = ReachAvoidProblem(dyn, None, failure, 1.0, "avoid")
    torch.testing.assert_close(avoid.terminal_value(x), g)
    torch.testing.assert_close(avoid.project(v, None, g), torch.minimum(v, g))


def test_problem_constructor_checks():
    dyn, failure = DoubleIntegrator(), Complement(Box((-2.0, None), (2.0, None)))
    with pytest.raises(ValueError, match="horizon must be positive"):
        ReachAvoidProblem(dyn, Box((0.0, None), (1.0, None)), failure, 0.0)
    with pytest.raises(ValueError, match="needs a target"):
        ReachAvoidProblem(dyn, None, failure, 1.0, "tube")
    with pytest.raises(ValueError):
        ReachAvoidProblem(dyn, None, failure, 1.0, "reach")


@pytest.mark.parametrize(
    "changes, match",
    [
        (dict(wind=3.0), r"unknown problem key\(s\) \['wind'\]"),
        (dict(mode="reach"), r"unknown mode 'reach'.*\['tube', 'set', 'avoid'\]"),
        (dict(failure=None), r"missing 'failure'"),
        (dict(dynamics=None), r"missing 'dynamics'"),
        (dict(horizon=None), r"missing 'horizon'"),
        (dict(horizon=-1.0), "horizon must be positive"),
        (dict(horizon="soon"), "horizon"),
        (dict(dynamics={"name": "segway"}), "unknown dynamics 'segway'"),
        (
            dict(dynamics={"name": "cartpole", "mass": 2.0}),
            r"unknown key\(s\) \['mass'\] for dynamics 'cartpole'",
        ),
        (dict(dynamics={"name": "cartpole", "cart_mass": -1.0}), "cart_mass must be positive"),
        (dict(target={"type": "sphere"}), "target: unknown set type 'sphere'"),
        (
            dict(failure={"type": "box", "lo": [0], "hi": [1], "x": 1}),
            r"failure: unknown key\(s\) \['x'\]",
        ),
        (dict(mode="tube", target=None), "needs a target"),
    ],
)
def test_config_errors_are_value_errors_naming_the_problem(changes, match):
    with pytest.raises(ValueError, match=match) as info:
        problem_from_config(cfg(**changes))
    assert "'cartpole_test'" in str(info.value), f"error does not name the problem: {info.value}"


def test_config_error_without_a_name_still_says_problem():
    c = cfg(wind=1.0)
    del c["name"]
    with pytest.raises(ValueError, match=r"problem config.*unknown problem key"):
        problem_from_config(c)


def test_avoid_mode_needs_no_target_and_ignores_it():
    p = problem_from_config(cfg(mode="avoid", target=None))
    x = torch.tensor([[0.0, 0.0, 0.0, 0.0], [1.6, 0.0, 0.0, 0.0]], dtype=torch.float64)
    torch.testing.assert_close(p.terminal_value(x), p.safety_function(x))


def test_double_integrator_config_and_numbers_as_strings():
    p = problem_from_config(
        {
            "dynamics": {"name": "double_integrator", "u_max": 2.0, "disturbance": 0.5},
            "target": {"type": "box", "lo": ["-1/4", None], "hi": ["1/4", None]},
            "failure": {
                "type": "complement",
                "set": {"type": "box", "lo": [-1, None], "hi": [1, None]},
            },
            "horizon": 2,
            "mode": "set",
        }
    )
    assert isinstance(p.dynamics, DoubleIntegrator) and p.mode is Mode.SET
    assert p.dynamics.u_hi.tolist() == [2.0] and p.dynamics.d_hi.tolist() == [0.5]
    np.testing.assert_allclose(
        p.target_function(torch.tensor([[0.0, 5.0]], dtype=torch.float64)).numpy(), [0.25]
    )


def test_dynamics_from_config_errors():
    with pytest.raises(ValueError, match="unknown dynamics None"):
        dynamics_from_config({"u_max": 1.0})
    with pytest.raises(ValueError, match=r"\['umax'\]"):
        dynamics_from_config({"name": "double_integrator", "umax": 1.0})
