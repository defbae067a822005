"""NeuralValue: the ValueFunction contract, frozen time, delta, files and their errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from neural_helpers import network

from deepra.neural.value import CheckpointError, NeuralValue, config_differences, save_network
from deepra.value import ValueFunction


@pytest.fixture(scope="module")
def cartpole():
    pcfg, model = network("cartpole", [], torch.float64)
    return pcfg, NeuralValue(model)


def states(n, seed=0):
    g = torch.Generator().manual_seed(seed)
    lo = torch.tensor([-1.9, -3.1, -10, -10], dtype=torch.float64)
    return lo + 2 * lo.abs() * torch.rand(n, 4, generator=g, dtype=torch.float64)


def test_evaluate_batched_shapes_and_consistency(cartpole):
    _, nv = cartpole
    assert isinstance(nv, ValueFunction) and nv.state_dim == 4 and nv.horizon == 10.0
    x = states(24).reshape(2, 3, 4, 4)
    ev = nv.evaluate(x, -2.5)
    assert ev.value.shape == (2, 3, 4) and ev.dvdt.shape == (2, 3, 4)
    assert ev.grad.shape == (2, 3, 4, 4)
    assert not ev.value.requires_grad and not ev.grad.requires_grad
    torch.testing.assert_close(nv.value(x, -2.5), ev.value, rtol=0, atol=1e-12)
    # per-state times broadcast like the grid's
    t = torch.linspace(-10, 0, 24, dtype=torch.float64).reshape(2, 3, 4)
    ev_t = nv.evaluate(x, t)
    one = nv.evaluate(x[1, 2, 3], float(t[1, 2, 3]))
    assert float(one.value) == pytest.approx(float(ev_t.value[1, 2, 3]), abs=1e-12)
    # chunked evaluation is the same as one batch
    small = NeuralValue(nv.model, batch_size=5)
    torch.testing.assert_close(small.evaluate(x, t).grad, ev_t.grad, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4\)"):
        nv.evaluate(torch.zeros(3, 2), 0.0)


def test_evaluate_works_inside_no_grad(cartpole):
    _, nv = cartpole
    x = states(10)
    ev = nv.evaluate(x, -1.0)
    with torch.no_grad():
        ev2 = nv.evaluate(x, -1.0)
    torch.testing.assert_close(ev2.grad, ev.grad)


def test_frozen_beyond_the_horizon(cartpole):
    _, nv = cartpole
    x = states(100)
    at_h = nv.evaluate(x, -10.0)
    beyond = nv.evaluate(x, -15.0)
    assert torch.equal(beyond.value, at_h.value)
    assert torch.equal(beyond.grad, at_h.grad)
    assert torch.equal(beyond.dvdt, torch.zeros(100, dtype=torch.float64))
    g = nv.problem.safety_function(x)
    assert (at_h.dvdt[at_h.value < g] != 0).all()  # where V = g (clamped) it is g's: 0
    after = nv.evaluate(x, 0.5)  # past the deadline: the terminal value, frozen
    assert torch.equal(after.value, nv.evaluate(x, 0.0).value)
    assert torch.equal(after.dvdt, torch.zeros(100, dtype=torch.float64))


def test_delta_shifts_only_the_value(cartpole):
    _, nv = cartpole
    x = states(50)
    base = nv.evaluate(x, -3.0)
    shifted = nv.with_delta(0.25).evaluate(x, -3.0)
    torch.testing.assert_close(shifted.value, base.value - 0.25, rtol=0, atol=1e-12)
    assert torch.equal(shifted.dvdt, base.dvdt) and torch.equal(shifted.grad, base.grad)


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["neural.model.input=raw"],
        ["neural.model.boundary=construction", "neural.model.terminal_decay=0.1"],
        ["neural.model.boundary=construction", "neural.model.terminal_decay=null"],
        ["neural.model.value_cap=0.13"],  # some capped
        ["neural.model.input_stretch=[0,0,8,8]"],  # the sinh stretch of the inputs
    ],
)
@pytest.mark.parametrize("t", [-4.0, -10.0, -12.5, 0.0, 0.5])
def test_evaluate_one_matches_evaluate(overrides, t):
    """The numpy single-state path (float64) against the batched autograd one (float32 net)."""
    _, model = network("cartpole", overrides)
    nv = NeuralValue(model, delta=0.1)
    for x in states(5, seed=7):
        v, vt, g = nv.evaluate_one(x.numpy(), t)
        ev = nv.evaluate(x, t)
        assert isinstance(v, float) and isinstance(vt, float)
        assert isinstance(g, np.ndarray) and g.shape == (4,) and g.dtype == np.float64
        assert v == pytest.approx(float(ev.value), abs=1e-5)
        assert vt == pytest.approx(float(ev.dvdt), abs=1e-4)
        np.testing.assert_allclose(g, ev.grad.numpy(), atol=1e-4)
        if not -10.0 <= t <= 0.0:
            assert vt == 0.0
        if model.cap is not None:
            assert v <= model.cap - 0.1 + 1e-12
    many = nv.values_at(states(5, seed=7).numpy(), t)  # the filter's fallback scores with it
    one = [nv.evaluate_one(x.numpy(), t)[0] for x in states(5, seed=7)]
    assert many.dtype == np.float64 and many.shape == (5,)
    np.testing.assert_allclose(many, one, atol=1e-5)


def test_evaluate_one_follows_weight_updates():
    _, model = network("double_integrator", [])
    nv = NeuralValue(model, safety_clamp=False)  # the raw network: +1 would cross g = 0.9
    x = np.array([0.1, -0.2])
    before = nv.evaluate_one(x, -1.0)[0]
    with torch.no_grad():
        model.net.out.bias.add_(1.0)  # as an optimiser step would
    assert nv.evaluate_one(x, -1.0)[0] == pytest.approx(before + 1.0, abs=1e-6)  # float32 bias
    with pytest.raises(ValueError, match="non-finite"):
        nv.evaluate_one(np.array([np.nan, 0.0]), -1.0)


def test_save_load_round_trip(cartpole, tmp_path):
    pcfg, nv = cartpole
    path = nv.with_delta(0.05).save(tmp_path / "v.pt", pcfg)
    loaded = NeuralValue.load(path, problem=pcfg)
    assert loaded.delta == 0.05 and loaded.metadata["path"] == str(path)
    assert NeuralValue.load(path, delta=0.0).delta == 0.0
    x = states(40)
    a, b = nv.with_delta(0.05).evaluate(x, -6.0), loaded.evaluate(x, -6.0)
    assert torch.equal(a.value, b.value) and torch.equal(a.grad, b.grad)
    assert not any(p.requires_grad for p in loaded.model.parameters())
    assert "SIREN 2x16" in repr(loaded) and "delta 0.05" in repr(loaded)


def test_load_refuses_another_problem(cartpole, tmp_path):
    pcfg, nv = cartpole
    path = nv.save(tmp_path / "v.pt", pcfg)
    other = {**pcfg, "dynamics": {**pcfg["dynamics"], "disturbance": [0.0, 0.0, 0.1, 0.1]}}
    with pytest.raises(CheckpointError, match=r"different problem.*dynamics\.disturbance\[0\]"):
        NeuralValue.load(path, problem=other)
    with pytest.raises(ValueError, match=r"horizon: 10\.0 vs 5\.0"):
        NeuralValue.load(path, problem={**pcfg, "horizon": 5.0})
    # the label and the grid's resolution do not define the problem
    renamed = {**pcfg, "name": "other", "grid": {**pcfg["grid"], "shape": [5, 5, 5, 5]}}
    NeuralValue.load(path, problem=renamed)


def test_missing_and_corrupt_files(cartpole, tmp_path):
    pcfg, nv = cartpole
    with pytest.raises(CheckpointError, match="no network file at"):
        NeuralValue.load(tmp_path / "nope.pt")
    path = nv.save(tmp_path / "v.pt", pcfg)
    data = path.read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        NeuralValue.load(tmp_path / "cut.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        NeuralValue.load(tmp_path / "junk.pt")
    torch.save({"format": "something else"}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not a deepra network file"):
        NeuralValue.load(tmp_path / "foreign.pt")
    # weights changed after saving: the checksum catches it
    payload = torch.load(path, weights_only=True)
    key = next(iter(payload["state_dict"]))
    payload["state_dict"][key] = payload["state_dict"][key] + 1
    torch.save(payload, tmp_path / "tampered.pt")
    with pytest.raises(CheckpointError, match="checksum"):
        NeuralValue.load(tmp_path / "tampered.pt")


def test_save_is_atomic(cartpole, tmp_path, monkeypatch):
    """A save that fails half-way leaves the previous file intact and no temporary behind."""
    pcfg, nv = cartpole
    path = nv.save(tmp_path / "v.pt", pcfg)
    before = path.read_bytes()

    def broken(obj, f, *a, **k):
        with open(f, "wb") as fh:
            fh.write(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", broken)
    with pytest.raises(OSError, match="disk full"):
        save_network(nv.model, pcfg, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["v.pt"]


def test_config_differences_paths():
    a = {"x": 1, "y": {"z": [1, 2]}, "w": 3}
    b = {"x": 1, "y": {"z": [1, 5]}, "v": 4}
    assert config_differences(a, b) == [
        "v: '<missing>' vs 4",
        "w: 3 vs '<missing>'",
        "y.z[1]: 2 vs 5",
    ]


def test_value_cap_bounds_the_value_and_flattens_it():
    _, model = network("cartpole", ["neural.model.value_cap=0.13"])
    x = states(200, seed=3)
    ev = NeuralValue(model, safety_clamp=False).evaluate(x, -5.0)
    capped = ev.value >= 0.13 - 1e-7
    assert ev.value.max() <= 0.13 + 1e-7 and 0 < int(capped.sum()) < len(x)
    assert torch.equal(ev.grad[capped], torch.zeros_like(ev.grad[capped]))
    with pytest.raises(ValueError, match="value_cap"):
        network("cartpole", ["neural.model.value_cap=-1"])


def test_failure_bound_holds_v_below_g_in_training_too():
    _, free = network("cartpole", ["neural.model.output_scale=50"], torch.float64)
    _, bound = network(
        "cartpole",
        ["neural.model.output_scale=50", "neural.model.failure_bound=true"],
        torch.float64,
    )
    bound.load_state_dict(free.state_dict())
    x = states(400, seed=5).requires_grad_(True)
    tau = torch.full((400,), 3.0, dtype=torch.float64)
    g = bound.problem.safety_function(x)
    v_free, v = free(x, tau), bound(x, tau)
    over = v_free > g
    assert 0 < int(over.sum()) < 400  # the free network breaks V <= g somewhere, not everywhere
    torch.testing.assert_close(v, torch.minimum(v_free, g), rtol=0, atol=0)
    # where the bound holds V at g its input gradient is g's: the loss sees the obstacle
    dv, dg = (torch.autograd.grad(f.sum(), x, retain_graph=True)[0] for f in (v, g))
    torch.testing.assert_close(dv[over], dg[over])


def test_safety_clamp_keeps_v_below_g():
    problem_cfg, model = network("cartpole", ["neural.model.output_scale=50"])
    x = states(400, seed=5)
    g = NeuralValue(model).problem.safety_function(x)
    on, off = NeuralValue(model), NeuralValue(model, safety_clamp=False)
    v_on, v_off = on.value(x, -3.0), off.value(x, -3.0)
    assert bool((v_on <= g + 1e-9).all())
    assert bool((v_off > g).any())  # the raw network breaks V <= g somewhere
    ev = on.evaluate(x, -3.0)
    torch.testing.assert_close(ev.value, v_on, rtol=0, atol=1e-6)
    clamped = v_off > g
    # where clamped, the value and its gradient are g's (and time-independent)
    assert bool((ev.dvdt[clamped] == 0).all())
    i = int(torch.nonzero(clamped)[0])
    v1, vt1, g1 = on.evaluate_one(x[i].numpy(), -3.0)
    assert v1 == pytest.approx(float(g[i]), abs=1e-9) and vt1 == 0.0
    np.testing.assert_allclose(g1, ev.grad[i].numpy(), atol=1e-9)
