"""The SIREN value network: initialisation, input encoding, periodicity, exact boundary."""

from __future__ import annotations

import math

import pytest
import torch
from neural_helpers import network

from deepra.neural.model import ModelConfig, Siren
from deepra.problem import Mode, problem_from_config

PI = math.pi


def cartpole_states(n, seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    lo = torch.tensor([-1.9, -PI, -10, -10], dtype=dtype)
    hi = torch.tensor([1.9, PI, 10, 10], dtype=dtype)
    return lo + (hi - lo) * torch.rand(n, 4, generator=g, dtype=dtype)


def test_deepreach_initialisation_bounds():
    torch.manual_seed(0)
    net = Siren(5, 64, 3, 30.0, "deepreach")
    layers = [*net.hidden, net.out]
    assert [la.in_features for la in layers] == [5, 64, 64, 64]
    assert float(layers[0].weight.detach().abs().max()) <= 1 / 5
    assert float(layers[0].weight.detach().abs().max()) > 0.9 / 5  # uniform over the whole range
    for la in layers[1:]:
        bound = math.sqrt(6 / la.in_features) / 30
        assert float(la.weight.detach().abs().max()) <= bound
        assert float(la.weight.detach().abs().max()) > 0.9 * bound
    torch.manual_seed(0)
    plain = Siren(5, 64, 3, 30.0, "torch")
    assert float(plain.hidden[1].weight.detach().abs().max()) > 2 * math.sqrt(6 / 64) / 30


@pytest.mark.parametrize("encoding", ["features", "raw"])
def test_value_is_periodic_in_theta(encoding):
    _, model = network("cartpole", [f"neural.model.input={encoding}"], torch.float64)
    x = cartpole_states(500)
    tau = torch.rand(500, dtype=torch.float64) * 10
    shifted = x.clone()
    shifted[:, 1] += 2 * PI
    back = x.clone()
    back[:, 1] -= 4 * PI
    with torch.no_grad():
        v = model(x, tau)
        torch.testing.assert_close(model(shifted, tau), v, rtol=0, atol=1e-9)
        torch.testing.assert_close(model(back, tau), v, rtol=0, atol=1e-9)
    # the features input is also smooth across the seam; raw is not (DeepReach's choice)
    seam = torch.tensor(
        [[0.0, PI - 1e-6, 0.0, 0.0], [0.0, -PI + 1e-6, 0.0, 0.0]], dtype=torch.float64
    )
    with torch.no_grad():
        vs = model(seam, torch.full((2,), 5.0, dtype=torch.float64))
    gap = float((vs[0] - vs[1]).abs())
    if encoding == "features":
        assert gap < 1e-4
    else:
        feats = model.encode(seam, torch.zeros(2, dtype=torch.float64))
        assert feats[0, 1] == pytest.approx(1 / 1.2, abs=1e-6)
        assert feats[1, 1] == pytest.approx(-1 / 1.2, abs=1e-6)


def test_features_encoding_normalises_to_the_grid_bounds():
    _, model = network("cartpole", [], torch.float64)
    x = torch.tensor([[-1.9, 0.0, -10.0, 10.0], [1.9, PI / 2, 0.0, -10.0]], dtype=torch.float64)
    tau = torch.tensor([0.0, 10.0], dtype=torch.float64)
    z = model.encode(x, tau)
    # [x, xdot, thetadot] scaled to [-1, 1], then sin, cos of theta, then 2 tau / T - 1
    expected = torch.tensor(
        [[-1.0, -1.0, 1.0, 0.0, 1.0, -1.0], [1.0, 0.0, -1.0, 1.0, 0.0, 1.0]], dtype=torch.float64
    )
    torch.testing.assert_close(z, expected, atol=1e-12, rtol=0)


@pytest.mark.parametrize(
    "problem,mode,decay",
    [
        ("cartpole", "tube", "null"),
        ("cartpole", "set", "null"),
        ("cartpole", "avoid", "null"),
        ("double_integrator", "tube", "0.05"),
    ],
)
def test_boundary_by_construction_is_exact(problem, mode, decay):
    pcfg, model = network(
        problem,
        [
            "neural.model.boundary=construction",
            f"neural.model.terminal_decay={decay}",
            f"problem.mode={mode}",
        ],
    )  # float32 network, float64 states: the terminal part still comes out in float64
    prob = problem_from_config(pcfg)
    assert prob.mode is Mode(mode)
    n = prob.dynamics.state_dim
    x = cartpole_states(2000) if n == 4 else torch.rand(2000, 2, dtype=torch.float64) * 3 - 1.5
    with torch.no_grad():
        v0 = model(x, torch.zeros(2000, dtype=torch.float64))
        v1 = model(x, torch.full((2000,), 0.5, dtype=torch.float64))
    assert v0.dtype == torch.float64
    assert torch.equal(v0, prob.terminal_value(x))
    if mode == "avoid":
        assert torch.equal(v0, prob.safety_function(x))
    assert not torch.equal(v1, v0)  # away from the deadline the network does contribute


def test_boundary_loss_network_is_free_at_the_deadline():
    pcfg, model = network("double_integrator", ["neural.model.boundary=loss"])
    x = torch.rand(100, 2, dtype=torch.float64)
    with torch.no_grad():
        v0 = model(x, torch.zeros(100, dtype=torch.float64))
    assert not torch.allclose(v0, problem_from_config(pcfg).terminal_value(x))


def test_model_config_errors_name_the_key():
    good = dict(
        width=8,
        depth=2,
        omega_0=30.0,
        init="deepreach",
        input="features",
        angle_margin=1.2,
        boundary="construction",
        terminal_decay=None,
        output_scale=1.0,
    )
    assert ModelConfig.from_config(good).width == 8
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['colour'\] in neural.model"):
        ModelConfig.from_config({**good, "colour": "red"})
    with pytest.raises(ValueError, match=r"missing key\(s\) \['width'\]"):
        ModelConfig.from_config({k: v for k, v in good.items() if k != "width"})
    with pytest.raises(ValueError, match="unknown model input 'polar'"):
        ModelConfig.from_config({**good, "input": "polar"})
    with pytest.raises(ValueError, match="unknown model boundary"):
        ModelConfig.from_config({**good, "boundary": "hard"})
    with pytest.raises(ValueError, match="terminal_decay"):
        ModelConfig.from_config({**good, "terminal_decay": 0.0})
