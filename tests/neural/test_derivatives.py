"""The derivative routes against ``torch.autograd.grad`` (an independent route): values,
input derivatives and the parameter gradient of a loss built from them, for every model
configuration, in float64 to 1e-10."""

from __future__ import annotations

import warnings

import pytest
import torch
from neural_helpers import network, neural_config, train_config

from deepra.neural.derivatives import ROUTES, derivatives, unsupported
from deepra.neural.loss import LossConfig, reduce, residual
from deepra.neural.model import ValueNetwork
from deepra.neural.trainer import Trainer

pytestmark = pytest.mark.usefixtures("one_thread")

TOL = 1e-10
HAND = [r for r in ROUTES if r != "autograd"]

# (problem, overrides): every option of ModelConfig that changes what forward computes
CONFIGS = {
    "di_boundary_loss": ("double_integrator", []),
    "di_construction": ("double_integrator", ["neural.model.boundary=construction"]),
    "di_construction_decay_scale": (
        "double_integrator",
        [
            "neural.model.boundary=construction",
            "neural.model.terminal_decay=0.1",
            "neural.model.output_scale=0.7",
        ],
    ),
    "di_cap_squash_target_scale": (
        "double_integrator",
        [
            "neural.model.boundary=construction",
            "neural.model.terminal_decay=0.2",
            "neural.model.value_cap=0.01",
            "neural.model.squash=0.5",
            "neural.model.target_scale=unit",
        ],
    ),
    "di_stretch_depth3": (
        "double_integrator",
        ["neural.model.input_stretch=[3,5]", "neural.model.depth=3"],
    ),
    "di_failure_closed_avoid": (
        "double_integrator",
        [
            "neural.model.boundary=construction",
            "+problem.failure_closed=true",
            "problem.mode=avoid",
            "neural.sampling.near_target_share=0",
        ],
    ),
    "cartpole_backup_like": (
        "cartpole",
        ["neural.model.boundary=construction", "neural.model.terminal_decay=0.1"],
    ),
    "cartpole_stretch_cap": (
        "cartpole",
        [
            "neural.model.boundary=construction",
            "neural.model.input_stretch=[0,0,8,8]",
            "neural.model.value_cap=0.05",
        ],
    ),
    "cartpole_time_stretch_fourier": (
        "cartpole",
        [
            "neural.model.boundary=construction",
            "neural.model.input_stretch=[0,0,4,4]",
            "neural.model.time_stretch=10",
            "neural.model.fourier_features=6",
            "neural.model.fourier_scale=1.5",
        ],
    ),
    "cartpole_raw_loss": ("cartpole", ["neural.model.input=raw", "neural.model.depth=1"]),
    "cartpole_raw_construction_squash": (
        "cartpole",
        [
            "neural.model.input=raw",
            "neural.model.angle_margin=1.5",
            "neural.model.boundary=construction",
            "neural.model.squash=0.3",
            "neural.model.value_cap=0.2",
            "neural.model.depth=3",
        ],
    ),
}


def batch(model: ValueNetwork, n: int = 300, seed: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """States over 1.2x the grid box (angles past the seam too) and times over the horizon,
    some exactly at the deadline, in float64."""
    g = torch.Generator().manual_seed(seed)
    u = 2.4 * torch.rand(n, model.state_dim, generator=g, dtype=torch.float64) - 1.2
    x = model.centre + model.half_width * u
    t = -model.horizon * torch.rand(n, generator=g, dtype=torch.float64)
    t[::10] = 0.0
    return x, t


def make(name: str) -> ValueNetwork:
    problem, overrides = CONFIGS[name]
    # omega 10 and the deepreach init on a tiny network: sines well away from linear
    return network(problem, overrides, dtype=torch.float64)[1]


def close(a: torch.Tensor, b: torch.Tensor, tol: float = TOL) -> bool:
    return float((a - b).abs().max()) <= tol * max(1.0, float(b.abs().max()))


@pytest.mark.parametrize("route", HAND)
@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_routes_match_autograd(name, route):
    model = make(name)
    x, t = batch(model)
    ref = derivatives(model, x, t, create_graph=False, route="autograd")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = derivatives(model, x, t, create_graph=False, route=route)
    assert not [w for w in caught if "falls back" in str(w.message)]  # deepra's own: no fallback
    assert d.value.dtype == d.grad.dtype == d.dvdt.dtype == torch.float64
    assert d.grad.shape == ref.grad.shape and d.dvdt.shape == ref.dvdt.shape
    assert close(d.value, ref.value) and close(d.grad, ref.grad) and close(d.dvdt, ref.dvdt)
    assert not (d.value.requires_grad or d.grad.requires_grad or d.dvdt.requires_grad)
    if model.cap is not None:  # the cap's flat part is exercised, and not everywhere
        capped = ref.value >= model.cap
        assert 0 < int(capped.sum()) < capped.numel()


@pytest.mark.parametrize("route", HAND)
@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_parameter_gradient_of_a_loss_from_the_derivatives(name, route):
    """What training differentiates: the VI residual (V, V_t, grad V) and a boundary term."""
    model = make(name)
    x, t = batch(model)
    params = list(model.parameters())

    def loss_grads(r: str) -> list[torch.Tensor]:
        d = derivatives(model, x, t, create_graph=True, route=r)
        loss = reduce(residual(model.problem, x, d, model.config.squash), "l2")
        loss = loss + reduce(d.value[t == 0] - model.terminal(x[t == 0]), "l1")
        loss = loss + d.grad.square().mean() + d.dvdt.mean()
        grads = torch.autograd.grad(loss, params, allow_unused=True)
        return [torch.zeros_like(p) if g is None else g for p, g in zip(params, grads, strict=True)]

    ref = loss_grads("autograd")
    assert any(float(g.abs().max()) > 0 for g in ref)
    for a, b in zip(loss_grads(route), ref, strict=True):
        assert close(a, b)


@pytest.mark.parametrize("route", HAND)
def test_float32_network_with_float64_states(route):
    """A float32 network fed float64 states (the filter's case): float32 agreement."""
    _, model = network("cartpole", ["neural.model.boundary=construction"])
    x, t = batch(model.to(torch.float64))
    model = model.to(torch.float32)
    ref = derivatives(model, x, t, False, "autograd")
    d = derivatives(model, x, t, False, route)
    assert d.grad.dtype == torch.float64
    assert close(d.value, ref.value, 1e-5) and close(d.grad, ref.grad, 1e-4)
    assert close(d.dvdt, ref.dvdt, 1e-4)


def test_a_network_the_hand_routes_do_not_know_falls_back_with_a_warning():
    class Shifted(ValueNetwork):
        def forward(self, x, tau):
            return super().forward(x, tau) + x[..., 0] ** 2

    _, base = network(dtype=torch.float64)
    model = Shifted(base.problem, base.config, (-1.5, -2.0), (1.5, 2.0)).to(torch.float64)
    assert "overrides ValueNetwork.forward" in unsupported(model)
    assert unsupported(base) is None
    x, t = batch(model)
    ref = derivatives(model, x, t, False, "autograd")
    with pytest.warns(UserWarning, match="falls back to autograd: Shifted overrides"):
        d = derivatives(model, x, t, False, "reverse")
    assert torch.equal(d.grad, ref.grad)


def test_loss_derivatives_setting_is_checked_and_named():
    base = neural_config().loss.to_config()
    assert base["derivatives"] == "autograd"
    with pytest.raises(ValueError, match=r"neural\.loss\.derivatives.*'autograd'"):
        LossConfig.from_config({**base, "derivatives": "finite_differences"})
    with pytest.raises(ValueError, match="unknown derivatives route"):
        derivatives(network()[1], *batch(network()[1]), False, "nope")


@pytest.mark.parametrize(
    "problem, overrides",
    [
        ("double_integrator", []),  # residual and boundary loss
        ("cartpole", ["neural.loss.kind=backup", "neural.model.boundary=construction"]),
    ],
)
def test_training_runs_agree_across_routes(problem, overrides):
    """A few float64 training steps: every route gives the same weights up to rounding."""
    over = ["neural.train.dtype=float64", "neural.curriculum.pretrain_iterations=2", *overrides]
    weights = {}
    for route in ROUTES:
        cfg = neural_config(problem, [*over, f"neural.loss.derivatives={route}"])

        tr = Trainer(train_config(problem, over)["problem"], cfg, "unused")
        for _ in range(6):
            tr.step()
        weights[route] = torch.cat([p.detach().reshape(-1) for p in tr.model.parameters()])
    for route in HAND:
        assert close(weights[route], weights["autograd"], 1e-9), route


def test_compile_needs_a_route_it_can_differentiate():
    with pytest.raises(ValueError, match=r"neural\.train\.compile needs neural\.loss\.derivatives"):
        neural_config(overrides=["neural.train.compile=true"])
    # the backup loss differentiates only V: autograd is fine there
    neural_config(overrides=["neural.train.compile=true", "neural.loss.kind=backup"])


@pytest.mark.slow
def test_compiled_training_steps_equal_eager_ones():
    """``train.compile`` (about 20 s to compile here): the same weights as eager, no fallback."""
    over = ["neural.train.dtype=float64", "neural.curriculum.pretrain_iterations=2"]
    weights = {}
    for comp in (False, True):
        cfg = neural_config(
            overrides=[
                *over,
                "neural.loss.derivatives=reverse",
                f"neural.train.compile={str(comp).lower()}",
            ]
        )
        tr = Trainer(train_config(overrides=over)["problem"], cfg, "unused")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for _ in range(5):
                tr.step()
        assert not [w for w in caught if "torch.compile failed" in str(w.message)]
        weights[comp] = torch.cat([p.detach().reshape(-1) for p in tr.model.parameters()])
    assert close(weights[True], weights[False], 1e-9)


def test_a_run_resumes_under_another_route_also_from_before_the_keys(tmp_path, monkeypatch):
    """The route and compiling change only the rounding: a checkpoint resumes under either,
    also one written before ``loss.derivatives`` and ``train.compile`` existed."""
    pcfg = train_config()["problem"]
    state = Trainer.training_state

    def without_the_new_keys(self):
        out = state(self)
        del out["neural"]["loss"]["derivatives"], out["neural"]["train"]["compile"]
        return out

    monkeypatch.setattr(Trainer, "training_state", without_the_new_keys)
    Trainer(pcfg, neural_config(overrides=["neural.train.iterations=3"]), tmp_path).fit()
    monkeypatch.undo()
    over = ["neural.train.iterations=3", "neural.loss.derivatives=reverse"]
    tr = Trainer(pcfg, neural_config(overrides=over), tmp_path)
    tr.resume()
    assert tr.iteration == 3
