"""The SIREN value network: initialisation, input encoding, periodicity, exact boundary."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch
from neural_helpers import network

from deepra.grid import Grid, SolverSettings, solve
from deepra.neural.metrics import set_metrics, value_map
from deepra.neural.model import ModelConfig, Siren, rescaled_target
from deepra.neural.value import NeuralValue, save_network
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


def test_input_stretch_is_the_inverse_of_the_grid_stretch():
    _, model = network("cartpole", ["neural.model.input_stretch=[0,0,4,2]"], torch.float64)
    grid = Grid.from_config(
        {"lo": [-1.9, -PI, -10, -10], "hi": [1.9, PI, 10, 10], "shape": [5, 5, 21, 21],
         "stretch": [0, 0, 4, 2], "centre": [0, 0, 0, 0]},
        [1],
    )  # fmt: skip
    # the grid's stretched nodes are equally spaced in the network's input
    for dim, col in ((2, 1), (3, 2)):
        nodes = grid.axes[dim].nodes()
        x = torch.zeros(len(nodes), 4, dtype=torch.float64)
        x[:, dim] = torch.as_tensor(nodes, dtype=torch.float64)
        z = model.encode(x, torch.zeros(len(nodes), dtype=torch.float64))[:, col]
        torch.testing.assert_close(z, torch.linspace(-1, 1, len(nodes), dtype=torch.float64))
    # x (stretch 0) stays linear; the bounds still map to -1 and 1
    x = torch.tensor([[-1.9, 0.0, -10.0, 10.0], [0.95, 0.0, 0.0, 0.0]], dtype=torch.float64)
    z = model.encode(x, torch.zeros(2, dtype=torch.float64))
    torch.testing.assert_close(z[:, 0], torch.tensor([-1.0, 0.5], dtype=torch.float64))
    assert z[0, 1] == pytest.approx(-1.0) and z[0, 2] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="input_stretch needs input 'features' and 4 entries"):
        network("cartpole", ["neural.model.input_stretch=[0,4]"])
    with pytest.raises(ValueError, match="input_stretch needs input 'features'"):
        network("cartpole", ["neural.model.input_stretch=[0,0,4,4]", "neural.model.input=raw"])
    with pytest.raises(ValueError, match="input_stretch entries must be >= 0"):
        network("cartpole", ["neural.model.input_stretch=[0,0,-1,4]"])


def test_time_stretch_and_fourier_features_by_hand(tmp_path):
    """The time column is 2 asinh(s tau/T) / asinh(s) - 1; Fourier features append
    sin(B z), cos(B z) of the plain encoding z, with B = 2 pi sigma N(0, 1) kept with the
    network (a saved and reloaded one gives the same values)."""
    _, plain = network("cartpole", [], torch.float64)
    overrides = ["neural.model.time_stretch=10", "neural.model.fourier_features=5",
                 "neural.model.fourier_scale=2.0"]  # fmt: skip
    cfg, model = network("cartpole", overrides, torch.float64)
    x = cartpole_states(7)
    tau = torch.tensor([0.0, 0.5, 1.0, 2.5, 5.0, 8.0, 10.0], dtype=torch.float64)
    z = plain.encode(x, tau)
    z[:, -1] = 2 * torch.asinh(10 * tau / 10.0) / math.asinh(10.0) - 1
    assert z[0, -1] == -1.0 and z[-1, -1] == pytest.approx(1.0)
    b = model.fourier_b
    assert b.shape == (5, 6)
    # a N(0, 1) draw times 2 pi sigma: its spread is of that size, not 1 or 2 pi
    assert 0.5 * 4 * PI < float(b.std()) < 1.5 * 4 * PI
    expected = torch.cat([z, torch.sin(z @ b.T), torch.cos(z @ b.T)], dim=-1)
    torch.testing.assert_close(model.encode(x, tau), expected, atol=1e-12, rtol=0)
    save_network(model, cfg, tmp_path / "v.pt")
    back = NeuralValue.load(tmp_path / "v.pt", cfg)
    torch.testing.assert_close(back.value(x, -tau), NeuralValue(model).value(x, -tau))
    for bad, match in (("neural.model.time_stretch=0", "time_stretch must be positive"),
                       ("neural.model.fourier_features=-1", "fourier_features must be >= 0"),
                       ("neural.model.fourier_scale=0", "fourier_scale positive")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            network("cartpole", [bad])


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


def test_rescaled_target_keeps_the_sets_and_sizes_the_values():
    prob = problem_from_config(network("cartpole")[0])
    unit = rescaled_target(prob, "unit")
    g = torch.Generator().manual_seed(1)
    near = torch.tensor([-0.95, math.pi, 0.0, 0.0], dtype=torch.float64) + torch.tensor(
        [0.3, 0.5, 0.2, 0.5], dtype=torch.float64
    ) * (2 * torch.rand(20000, 4, generator=g, dtype=torch.float64) - 1)
    x = torch.cat([cartpole_states(20000), near])
    l0, l1 = prob.target_function(x), unit.target_function(x)
    assert torch.equal(l0 >= 0, l1 >= 0) and bool((l1 >= 0).any())
    # in units of the half-widths the box centre sits one unit from every face
    centre = torch.tensor([[-0.95, math.pi, 0.0, 0.0]], dtype=torch.float64)
    assert float(unit.target_function(centre)) == pytest.approx(1.0)
    assert float(prob.target_function(centre)) == pytest.approx(0.1)
    assert unit.failure is prob.failure and unit.config is prob.config
    listed = rescaled_target(prob, [2.0, 1.0, 1.0, 1.0])
    assert float(listed.target_function(centre)) == pytest.approx(0.1)  # xdot still binds
    with pytest.raises(ValueError, match="needs 4 entries"):
        rescaled_target(prob, [1.0, 2.0])
    with pytest.raises(ValueError, match="needs a box target"):
        rescaled_target(replace(prob, mode="avoid", target=None), "unit")


def test_rescaled_target_has_the_same_grid_zero_set():
    """The claim behind ``target_scale``, checked on the solver (independent of the network):
    the double integrator's tube value for the box target and for the same box in units of
    its half-widths (here 4x and 8x the distances per side) have the same ``V >= 0``."""
    pcfg = network("double_integrator")[0]
    prob = problem_from_config(pcfg)
    scaled = rescaled_target(prob, [4.0, 8.0])
    grid = Grid.from_bounds([-1.5, -2.0], [1.5, 2.0], [121, 121])
    s = SolverSettings.with_accuracy("very_high", dtype="float64", device="cpu", compile=False)
    a = solve(prob, grid, [-1.5, -0.5, 0.0], s, progress=False).values
    b = solve(scaled, grid, [-1.5, -0.5, 0.0], s, progress=False).values
    assert not torch.allclose(a, b)  # the values differ ...
    for k in range(2):
        sa, sb = a[k] >= 0, b[k] >= 0
        iou = float((sa & sb).sum()) / float((sa | sb).sum())
        assert iou > 0.97, f"slice {k}: IoU {iou}"  # ... their zero sets do not (to a cell)


def test_target_scale_network_and_metrics():
    over = [
        "neural.model.target_scale=unit",
        "neural.model.squash=1.0",
        "neural.model.boundary=construction",
    ]
    pcfg, model = network("cartpole", over)
    x = cartpole_states(500)
    with torch.no_grad():
        v0 = model(x, torch.zeros(500, dtype=torch.float64))
    expect = torch.tanh(rescaled_target(problem_from_config(pcfg), "unit").terminal_value(x))
    assert torch.allclose(v0, expect)
    nv = NeuralValue(model)
    m = set_metrics(nv.value(x, -1.0), nv.value(x, -1.0), **value_map(nv))
    assert math.isnan(m["mse"]) and m["iou"] == 1.0
    cfg = ModelConfig.from_config({**model.config.to_config(), "target_scale": [1, 2, 3, 4]})
    assert cfg.target_scale == (1.0, 2.0, 3.0, 4.0)
    assert cfg.to_config()["target_scale"] == [1.0, 2.0, 3.0, 4.0]  # plain data for checkpoints
    for bad in ("half", [1.0, -2.0], [], ["a"]):
        with pytest.raises(ValueError, match="target_scale"):
            ModelConfig.from_config({**model.config.to_config(), "target_scale": bad})
