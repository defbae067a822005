"""The VI residual: zero on an analytic solution, each branch by hand, autograd derivatives."""

from __future__ import annotations

import math

import pytest
import torch
from neural_helpers import network, neural_config, train_config

from deepra.dynamics import DoubleIntegrator
from deepra.neural.loss import (
    AdaptiveWeight,
    Derivatives,
    backup_target,
    causal_reduce,
    derivatives,
    grad_norm,
    level_weighted,
    reduce,
    residual,
    vi_residual,
)
from deepra.neural.trainer import Trainer
from deepra.problem import Mode, ReachAvoidProblem, problem_from_config
from deepra.sets import Box, Complement

TAU = 1.0


def tube_problem():
    """Double integrator, |u| <= 1, target x >= 1, a failure set far away (tests/grid)."""
    return ReachAvoidProblem(
        DoubleIntegrator(1.0),
        Box((1.0, None), (1e3, None)),
        Complement(Box((-100.0, -100.0), (100.0, 100.0))),
        TAU,
        "tube",
    )


def analytic_tube(x, t):
    """``V = max(x - 1, x + v tau + tau^2 / 2 - 1)``: full throttle, best position so far."""
    tau = -t
    return torch.maximum(x[:, 0] - 1, x[:, 0] + x[:, 1] * tau + tau**2 / 2 - 1)


def autograd_derivatives(fn, x, t):
    x = x.clone().requires_grad_(True)
    t = t.clone().requires_grad_(True)
    v = fn(x, t)
    gx, gt = torch.autograd.grad(v.sum(), (x, t))
    return x.detach(), Derivatives(v.detach(), gt, gx)


def test_residual_vanishes_on_the_analytic_tube_value():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(5000, 2, generator=g, dtype=torch.float64) * 6 - 3
    t = -TAU * torch.rand(5000, generator=g, dtype=torch.float64)
    x, d = autograd_derivatives(analytic_tube, x, t)
    r = residual(tube_problem(), x, d)
    assert float(r.abs().max()) < 1e-12
    # the sign of V_t matters: with dV/dtau in its place the residual is far from zero
    wrong = Derivatives(d.value, -d.dvdt, d.grad)
    assert float(residual(tube_problem(), x, wrong).abs().mean()) > 0.3
    # and so does the dynamics' own Hamiltonian: a value moving the wrong way is caught
    _, bad = autograd_derivatives(
        lambda x, t: torch.maximum(x[:, 0] - 1, x[:, 0] - x[:, 1] * (-t) + t**2 / 2 - 1), x, t
    )
    assert float(residual(tube_problem(), x, bad).abs().mean()) > 0.1


def test_residual_branches_by_hand():
    one = torch.ones(())
    l, g = torch.tensor(0.5), torch.tensor(2.0)
    # tube: min{g - V, max{l - V, V_t + H}}
    assert float(vi_residual(Mode.TUBE, one, -0.3 * one, 0.1 * one, l, g)) == pytest.approx(-0.2)
    assert float(vi_residual(Mode.TUBE, 0.2 * one, -0.3 * one, 0.1 * one, l, g)) == pytest.approx(
        0.3
    )
    assert float(vi_residual(Mode.TUBE, 3.0 * one, 0.0 * one, 5.0 * one, l, g)) == pytest.approx(
        -1.0
    )
    # set and avoid ignore l: min{g - V, V_t + H}
    for mode in (Mode.SET, Mode.AVOID):
        assert float(vi_residual(mode, one, -0.3 * one, 0.1 * one, None, g)) == pytest.approx(-0.2)
        assert float(vi_residual(mode, 0.2 * one, -0.3 * one, 0.5 * one, None, g)) == pytest.approx(
            0.2
        )
        assert float(vi_residual(mode, 3.0 * one, 0.0 * one, 5.0 * one, None, g)) == pytest.approx(
            -1.0
        )


def test_avoid_residual_vanishes_on_a_hand_made_value():
    """Avoid only, free drift (a negligible control), keep ``x <= 1``: moving right at ``v``,
    the worst margin over the time left is ``V = min_s g(x + v s) = 1 - x - v tau``."""
    prob = ReachAvoidProblem(
        DoubleIntegrator(1e-300), None, Complement(Box((-1e3, None), (1.0, None))), 1.0, "avoid"
    )
    g = torch.Generator().manual_seed(1)
    x = torch.rand(2000, 2, generator=g, dtype=torch.float64) * 2 - 1
    x[:, 1] = x[:, 1].abs()  # moving right: the wall ahead decides
    t = -torch.rand(2000, generator=g, dtype=torch.float64)
    x, d = autograd_derivatives(lambda x, t: 1 - x[:, 0] + x[:, 1] * t, x, t)
    assert float(residual(prob, x, d).abs().max()) < 1e-12


def test_derivatives_match_finite_differences():
    _, model = network("cartpole", [], torch.float64)
    g = torch.Generator().manual_seed(3)
    x = torch.rand(50, 4, generator=g, dtype=torch.float64) * 2 - 1
    t = -10 * torch.rand(50, generator=g, dtype=torch.float64)
    d = derivatives(model, x, t, create_graph=False)
    h = 1e-6
    for i in range(4):
        e = torch.zeros(4, dtype=torch.float64)
        e[i] = h
        with torch.no_grad():
            fd = (model(x + e, -t) - model(x - e, -t)) / (2 * h)
        torch.testing.assert_close(d.grad[:, i], fd, rtol=1e-5, atol=1e-6)
    with torch.no_grad():
        fd_t = (model(x, -(t + h)) - model(x, -(t - h))) / (2 * h)
    torch.testing.assert_close(d.dvdt, fd_t, rtol=1e-5, atol=1e-6)
    assert not d.value.requires_grad and not d.grad.requires_grad


def test_training_derivatives_keep_the_graph():
    _, model = network("double_integrator", [])
    x = torch.rand(20, 2)
    t = -torch.rand(20)
    d = derivatives(model, x, t, create_graph=True)
    prob = model.problem
    loss = reduce(residual(prob, x, d), "l1")
    loss.backward()  # second-order: through grad V into the parameters
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.parameters())


def test_reduce_norms():
    r = torch.tensor([1.0, -3.0])
    assert float(reduce(r, "l1")) == 2.0
    assert float(reduce(r, "l2")) == 5.0
    with pytest.raises(ValueError, match="unknown loss norm"):
        reduce(r, "linf")


def test_causal_weights_by_hand():
    # two bins of tau in [0, 2]: errors 1 and 3 in the first, 2 in the second
    r = torch.tensor([1.0, -3.0, 2.0], requires_grad=True)
    tau = torch.tensor([0.2, 0.9, 1.5])
    plain, w = causal_reduce(r, tau, 2.0, "l1", 0.0, 2)
    assert float(plain.detach()) == pytest.approx((2.0 + 2.0) / 2) and w.tolist() == [1.0, 1.0]
    loss, w = causal_reduce(r, tau, 2.0, "l1", 0.5, 2)
    # bin 0's mean is 2: bin 1 counts with exp(-0.5 * 2)
    assert w.tolist() == pytest.approx([1.0, math.exp(-1.0)])
    assert float(loss.detach()) == pytest.approx((2.0 + math.exp(-1.0) * 2.0) / 2)
    loss.backward()  # the weights carry no gradient: d loss / d r_i = w_bin sign(r_i) / (2 n_bin)
    assert r.grad.tolist() == pytest.approx([0.25, -0.25, math.exp(-1.0) / 2])
    # an empty bin neither counts in the mean nor breaks the weights; l2 squares
    sq, w = causal_reduce(torch.tensor([2.0]), torch.tensor([1.9]), 2.0, "l2", 1.0, 4)
    assert float(sq) == pytest.approx(4.0) and w.tolist() == [1.0, 1.0, 1.0, 1.0]
    with pytest.raises(ValueError, match="causal_eps"):
        neural_config(overrides=["neural.loss.causal_eps=-1"])
    # the trainer's losses go through it (double integrator: horizon 2 s)
    cfg = neural_config(overrides=["neural.loss.causal_eps=0.5", "neural.loss.causal_bins=2"])
    trainer = Trainer(train_config()["problem"], cfg, "unused")
    assert float(trainer._reduce(r.detach(), tau)) == pytest.approx(float(loss.detach()))


def test_level_weights_by_hand():
    # labels 0, 1 and 3 with eps 1: raw weights 1, 1/2, 1/4, mean 7/12
    r = torch.tensor([2.0, -2.0, 4.0], requires_grad=True)
    y = torch.tensor([0.0, -1.0, 3.0], requires_grad=True)
    out = level_weighted(r, y, 1.0)
    scale = 12 / 7
    assert out.tolist() == pytest.approx([2.0 * scale, -1.0 * scale, 1.0 * scale])
    out.sum().backward()  # the weights carry no gradient, to r or to the labels
    assert r.grad.tolist() == pytest.approx([scale, scale / 2, scale / 4]) and y.grad is None
    assert level_weighted(r, y, 0.0) is r
    with pytest.raises(ValueError, match="level_eps"):
        neural_config(overrides=["neural.loss.level_eps=-1"])


def test_adaptive_weight_is_the_gradient_norm_ratio():
    cfg = neural_config(
        "double_integrator",
        ["neural.loss.adaptive_momentum=0.0", "neural.loss.adaptive_every=2"],
    ).loss
    w = torch.nn.Parameter(torch.tensor([1.0, 2.0]))
    pde = (3 * w).sum()  # gradient (3, 3)
    bc = w.sum()  # gradient (1, 1)
    aw = AdaptiveWeight(cfg)
    assert aw.update(1, pde, bc, [w]) == cfg.boundary_weight  # not an update iteration
    assert aw.update(2, pde, bc, [w]) == pytest.approx(3.0)
    assert float(grad_norm(pde, [w])) == pytest.approx(3 * math.sqrt(2))
    aw.load_state_dict({"weight": 7.0})
    assert aw.state_dict() == {"weight": 7.0}


def test_residual_uses_the_problem_of_the_config():
    """The cartpole residual at rest, upright: V_t + H with the dynamics' own Hamiltonian."""
    pcfg, model = network("cartpole", [], torch.float64)
    prob = problem_from_config(pcfg)
    x = torch.zeros(1, 4, dtype=torch.float64)
    p = torch.tensor([[0.0, 1.0, 0.0, 0.0]], dtype=torch.float64)
    d = Derivatives(torch.zeros(1, dtype=torch.float64), torch.zeros(1, dtype=torch.float64), p)
    h = prob.dynamics.hamiltonian(x, p)
    r = residual(prob, x, d)
    l, g = prob.target_function(x), prob.safety_function(x)
    assert float(r) == pytest.approx(float(torch.minimum(g, torch.maximum(l, h))))


def test_gradient_backup_control_is_one_of_the_vertices():
    """``backup_control=gradient`` evaluates the single control the target's gradient picks,
    one of the candidates ``vertices`` maximises over: never above it, equal where the
    gradient's choice is the best vertex, and bounded by ``g`` and ``l`` the same way."""
    pcfg, target = network("double_integrator", ["neural.model.boundary=construction"])
    prob = problem_from_config(pcfg)
    g = torch.Generator().manual_seed(3)
    x = torch.rand(4000, 2, generator=g, dtype=torch.float64) * torch.tensor(
        [3.0, 4.0]
    ) - torch.tensor([1.5, 2.0])
    tau = torch.rand(4000, generator=g, dtype=torch.float64) * 2
    target = target.to(torch.float64)
    vert = backup_target(prob, target, x, tau, 0.1, "vertices")
    grad = backup_target(prob, target, x, tau, 0.1, "gradient")
    assert bool((grad <= vert + 1e-12).all())
    assert 0.2 < float((grad == vert).double().mean()) < 1.0
    assert bool((grad <= prob.safety_function(x)).all())
    assert bool((grad >= torch.minimum(prob.target_function(x), prob.safety_function(x))).all())
    with pytest.raises(ValueError, match="unknown backup control 'best'"):
        backup_target(prob, target, x, tau, 0.1, "best")
    with pytest.raises(ValueError, match="unknown loss backup_control 'best'"):
        neural_config(overrides=["neural.loss.backup_control=best"])


def test_pessimistic_backup_takes_the_smaller_network_per_candidate():
    # two independently initialised networks
    pcfg, target = network("double_integrator", ["neural.model.boundary=construction"], seed=5)
    older = network("double_integrator", ["neural.model.boundary=construction"], seed=6)[1]
    prob = problem_from_config(pcfg)
    target, older = target.to(torch.float64), older.to(torch.float64)
    g = torch.Generator().manual_seed(4)
    x = torch.rand(3000, 2, generator=g, dtype=torch.float64) * 3 - 1.5
    tau = 0.1 + torch.rand(3000, generator=g, dtype=torch.float64) * 1.9  # past the first step
    plain = backup_target(prob, target, x, tau, 0.1)
    same = backup_target(prob, target, x, tau, 0.1, older=target)
    assert torch.equal(plain, same)  # min(V, V) = V
    both = backup_target(prob, target, x, tau, 0.1, older=older)
    other = backup_target(prob, older, x, tau, 0.1)
    assert (
        bool((both <= plain + 1e-12).all()) and float((both < plain - 1e-9).double().mean()) > 0.03
    )
    assert bool((both <= prob.safety_function(x)).all())
    assert not torch.equal(both, other)  # the disturbance still comes from the target alone
