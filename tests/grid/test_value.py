"""GridValue: exact on multilinear data, periodic wrap, conservative outside, frozen in time."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from reference import sinh_parameters

from deepra.grid import Axis, Grid, GridValue
from deepra.grid.value import splice_end
from deepra.value import ShiftedValue

TIMES = torch.tensor([-1.0, -0.4, 0.0], dtype=torch.float64)


def bounded_grid():
    return Grid.from_bounds([-1.0, 0.0, -2.0], [2.0, 3.0, 2.0], [4, 7, 3])


def multilinear(x, t):
    """A function multilinear in (x1, x2, x3, t): the interpolant reproduces it exactly."""
    x1, x2, x3 = x[..., 0], x[..., 1], x[..., 2]
    v = (
        0.7
        + 1.5 * x1
        - 2.0 * x2
        + 0.5 * x3
        + 0.3 * x1 * x2
        - 0.2 * x1 * x2 * x3
        + 1.1 * t
        + 0.4 * t * x3
    )
    grad = np.stack(
        [
            1.5 + 0.3 * x2 - 0.2 * x2 * x3,
            -2.0 + 0.3 * x1 - 0.2 * x1 * x3,
            0.5 - 0.2 * x1 * x2 + 0.4 * t,
        ],
        -1,
    )
    dvdt = 1.1 + 0.4 * x3
    return v, grad, dvdt


def grid_value(grid, fn, times=TIMES, dtype=torch.float64):
    X = grid.states().numpy()
    vals = np.stack([fn(X, float(t))[0] for t in times])
    return GridValue(grid, times, torch.tensor(vals, dtype=dtype))


def test_value_grad_and_dvdt_are_exact_on_multilinear_data():
    grid = bounded_grid()
    gv = grid_value(grid, multilinear)
    rng = np.random.default_rng(0)
    x = rng.uniform(grid.lo, grid.hi, (500, 3))
    x[:5] = grid.states().numpy().reshape(-1, 3)[[0, 7, 30, 50, 83]]  # nodes too
    t = rng.uniform(-1.0, 0.0, 500)
    t[:3] = [-1.0, -0.4, 0.0]
    ev = gv.evaluate(torch.tensor(x), torch.tensor(t))
    v, grad, dvdt = multilinear(x, t)
    np.testing.assert_allclose(ev.value.numpy(), v, atol=1e-12)
    np.testing.assert_allclose(ev.grad.numpy(), grad, atol=1e-12)
    np.testing.assert_allclose(ev.dvdt.numpy(), dvdt, atol=1e-12)
    # the convenience methods agree
    torch.testing.assert_close(gv(torch.tensor(x), torch.tensor(t)), ev.value)
    torch.testing.assert_close(gv.gradient(torch.tensor(x), torch.tensor(t)), ev.grad)
    torch.testing.assert_close(gv.time_derivative(torch.tensor(x), torch.tensor(t)), ev.dvdt)


def test_interpolation_matches_scipy_on_random_data():
    from scipy.interpolate import RegularGridInterpolator

    grid = bounded_grid()
    rng = np.random.default_rng(1)
    vals = rng.standard_normal((3, *grid.shape))
    gv = GridValue(grid, TIMES, torch.tensor(vals))
    x = rng.uniform(grid.lo, grid.hi, (300, 3))
    for k, t in enumerate(TIMES.tolist()):
        ref = RegularGridInterpolator([c.numpy() for c in grid.coordinate_vectors()], vals[k])(x)
        np.testing.assert_allclose(gv.value(torch.tensor(x), t).numpy(), ref, atol=1e-12)
    # halfway between two slices: the average
    ref = [
        RegularGridInterpolator([c.numpy() for c in grid.coordinate_vectors()], vals[k])(x)
        for k in (1, 2)
    ]
    np.testing.assert_allclose(
        gv.value(torch.tensor(x), -0.2).numpy(), (ref[0] + ref[1]) / 2, atol=1e-12
    )
    np.testing.assert_allclose(
        gv.time_derivative(torch.tensor(x), -0.2).numpy(), (ref[1] - ref[0]) / 0.4, atol=1e-10
    )
    # value() skips the derivatives' work; evaluate() gives the same value
    t = torch.tensor(rng.uniform(-1.0, 0.0, 300))
    assert torch.equal(gv.value(torch.tensor(x), t), gv.evaluate(torch.tensor(x), t).value)


def test_batched_shapes_and_per_sample_times():
    grid = bounded_grid()
    gv = grid_value(grid, multilinear)
    rng = np.random.default_rng(2)
    x = rng.uniform(grid.lo, grid.hi, (2, 5, 3))
    t = rng.uniform(-1, 0, (2, 5))
    ev = gv.evaluate(torch.tensor(x), torch.tensor(t))
    assert ev.value.shape == (2, 5) and ev.dvdt.shape == (2, 5) and ev.grad.shape == (2, 5, 3)
    np.testing.assert_allclose(ev.value.numpy(), multilinear(x, t)[0], atol=1e-12)
    # a scalar time broadcasts; a single state works
    assert gv.value(torch.tensor(x), -0.5).shape == (2, 5)
    assert gv.value(torch.tensor(x[0, 0]), -0.5).shape == ()
    # float32 in, float32 out
    assert gv.evaluate(torch.tensor(x, dtype=torch.float32), -0.5).grad.dtype == torch.float32


def _sinh_map(lo, hi, c, beta):
    A, xi0 = sinh_parameters(lo, hi, c, beta)
    return (lambda xi: c + A * np.sinh(beta * (xi - xi0))), (
        lambda xi: A * beta * np.cosh(beta * (xi - xi0))
    )


def test_stretched_axis_interpolates_linearly_in_the_computational_coordinate():
    lo, hi, c, beta, n = -10.0, 10.0, 1.0, 4.0, 11
    grid = Grid((Axis(lo, hi, n, stretch=beta, centre=c), Axis(0.0, 1.0, 2)))
    to_x, dx_dxi = _sinh_map(lo, hi, c, beta)
    rng = np.random.default_rng(3)
    node_vals = rng.standard_normal(n)
    vals = np.repeat(node_vals[:, None], 2, 1)[None]  # constant in the second coordinate
    gv = GridValue(grid, torch.tensor([0.0]), torch.tensor(vals))
    j = rng.integers(0, n - 1, 200)
    f = rng.uniform(0, 1, 200)
    xi = (j + f) / (n - 1)
    x = np.stack([to_x(xi), rng.uniform(0, 1, 200)], -1)
    ev = gv.evaluate(torch.tensor(x), 0.0)
    want = (1 - f) * node_vals[j] + f * node_vals[j + 1]
    np.testing.assert_allclose(ev.value.numpy(), want, atol=1e-9)
    want_grad = (node_vals[j + 1] - node_vals[j]) * (n - 1) / dx_dxi(xi)
    np.testing.assert_allclose(ev.grad[:, 0].numpy(), want_grad, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(ev.grad[:, 1].numpy(), 0.0, atol=1e-12)
    # at the nodes, the stored values
    nodes = np.stack([grid.axes[0].nodes().numpy(), np.full(n, 0.5)], -1)
    np.testing.assert_allclose(gv.value(torch.tensor(nodes), 0.0).numpy(), node_vals, atol=1e-12)


def periodic_grid():
    return Grid.from_bounds([-1.0, -math.pi], [1.0, math.pi], [3, 8], periodic_dims=(1,))


def test_periodic_wrap():
    grid = periodic_grid()
    rng = np.random.default_rng(4)
    vals = torch.tensor(rng.standard_normal((2, *grid.shape)))
    gv = GridValue(grid, torch.tensor([-1.0, 0.0], dtype=torch.float64), vals)
    x = rng.uniform([-1, -math.pi], [1, math.pi], (100, 2))
    base = gv.evaluate(torch.tensor(x), -0.3)
    for k in (1, -1, 3, -3):
        shifted = x.copy()
        shifted[:, 1] += 2 * math.pi * k
        ev = gv.evaluate(torch.tensor(shifted), -0.3)
        torch.testing.assert_close(ev.value, base.value, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(ev.grad, base.grad, rtol=1e-9, atol=1e-9)
    # theta in the wrap cell between the last node (pi - h) and pi == -pi: by hand
    h = 2 * math.pi / 8
    v = vals[1].numpy()  # t = 0 slice
    for f in (0.0, 0.25, 0.5, 0.9):
        th = math.pi - h + f * h
        got = gv.evaluate(torch.tensor([[-1.0, th]], dtype=torch.float64), 0.0)
        np.testing.assert_allclose(got.value.item(), (1 - f) * v[0, 7] + f * v[0, 0], atol=1e-12)
        np.testing.assert_allclose(got.grad[0, 1].item(), (v[0, 0] - v[0, 7]) / h, atol=1e-9)
    # exactly at pi and at -pi: node 0
    for th in (math.pi, -math.pi):
        got = gv.value(torch.tensor([[1.0, th]], dtype=torch.float64), 0.0)
        np.testing.assert_allclose(got.item(), v[2, 0], atol=1e-12)


def test_outside_the_bounded_axes_is_negative_and_finite():
    grid = Grid.from_bounds(
        [-1.0, -math.pi, 0.0], [1.0, math.pi, 2.0], [3, 8, 3], periodic_dims=(1,)
    )
    vals = torch.full((1, *grid.shape), 5.0, dtype=torch.float64)
    gv = GridValue(grid, torch.tensor([0.0]), vals)
    x = torch.tensor(
        [
            [1.3, 0.0, 1.0],  # 0.3 beyond x's upper end
            [-1.0 - 2.0, 50.0, 1.0],  # 2 beyond; theta just wraps
            [1.1, 0.0, -0.5],  # both bounded coordinates out: the larger excess
            [0.0, 1e6, 1.0],  # a periodic coordinate is never outside
            [1e6, 0.0, -1e6],
        ],
        dtype=torch.float64,
    )
    ev = gv.evaluate(x, 0.0)
    np.testing.assert_allclose(ev.value.numpy(), [-0.3, -2.0, -0.5, 5.0, -1e6], rtol=1e-12)
    assert torch.isfinite(ev.grad).all() and torch.isfinite(ev.dvdt).all()
    # a negative value inside stays what it is when it is already below -dist
    gv2 = GridValue(
        grid, torch.tensor([0.0]), torch.full((1, *grid.shape), -4.0, dtype=torch.float64)
    )
    np.testing.assert_allclose(gv2.value(x[:1], 0.0).numpy(), [-4.0])
    # random far-away states: never NaN, always negative
    rng = np.random.default_rng(5)
    far = torch.tensor(rng.uniform(-1e3, 1e3, (1000, 3)))
    far = far[(far[:, 0].abs() > 1) | (far[:, 2] < 0) | (far[:, 2] > 2)]
    val = gv.value(far, 0.0)
    assert torch.isfinite(val).all() and (val < 0).all()


def test_outside_gradient_is_the_clamped_one():
    grid = bounded_grid()
    gv = grid_value(grid, multilinear)
    x = np.array([[2.5, 1.0, 0.5]])
    ev = gv.evaluate(torch.tensor(x), -0.4)
    np.testing.assert_allclose(
        ev.grad.numpy(), multilinear(np.array([[2.0, 1.0, 0.5]]), -0.4)[1], atol=1e-12
    )
    assert ev.value.item() < 0


def test_before_the_horizon_the_value_is_frozen():
    grid = bounded_grid()
    gv = grid_value(grid, multilinear)
    assert gv.horizon == 1.0
    rng = np.random.default_rng(6)
    x = rng.uniform(grid.lo, grid.hi, (50, 3))
    for t in (-1.0 - 1e-9, -1.5, -100.0):
        ev = gv.evaluate(torch.tensor(x), t)
        np.testing.assert_allclose(ev.value.numpy(), multilinear(x, -1.0)[0], atol=1e-12)
        np.testing.assert_allclose(ev.grad.numpy(), multilinear(x, -1.0)[1], atol=1e-12)
        assert torch.equal(ev.dvdt, torch.zeros(50, dtype=torch.float64))
    # after the deadline: the t = 0 value, no time derivative
    ev = gv.evaluate(torch.tensor(x), 0.5)
    np.testing.assert_allclose(ev.value.numpy(), multilinear(x, 0.0)[0], atol=1e-12)
    assert torch.equal(ev.dvdt, torch.zeros(50, dtype=torch.float64))
    # mixed batch: each sample gets its own treatment
    t = torch.tensor([-5.0, -0.5, 1.0], dtype=torch.float64)
    ev = gv.evaluate(torch.tensor(x[:3]), t)
    np.testing.assert_allclose(
        ev.dvdt.numpy(), [0.0, multilinear(x[1:2], -0.5)[2][0], 0.0], atol=1e-12
    )


def test_single_time_slice_is_time_invariant():
    grid = bounded_grid()
    gv = grid_value(grid, multilinear, times=torch.tensor([-2.0], dtype=torch.float64))
    x = torch.tensor([[0.0, 1.0, 0.0]], dtype=torch.float64)
    for t in (-3.0, -2.0, 0.0):
        ev = gv.evaluate(x, t)
        np.testing.assert_allclose(ev.value.numpy(), multilinear(x.numpy(), -2.0)[0], atol=1e-12)
        assert ev.dvdt.item() == 0.0


def test_at_time_interpolates_slices():
    grid = bounded_grid()
    gv = grid_value(grid, multilinear)
    X = grid.states().numpy()
    np.testing.assert_allclose(gv.at_time(-0.7).numpy(), multilinear(X, -0.7)[0], atol=1e-12)
    np.testing.assert_allclose(gv.at_time(-3.0).numpy(), multilinear(X, -1.0)[0], atol=1e-12)


@pytest.mark.parametrize(
    "x, t, match",
    [
        (torch.zeros(4, 2), 0.0, r"shape \(\.\.\., 3\)"),
        (torch.zeros(4, 4), 0.0, r"shape \(\.\.\., 3\)"),
        (torch.tensor(1.0), 0.0, r"shape \(\.\.\., 3\)"),
        (torch.zeros(4, 3), torch.zeros(3), "do not broadcast"),
        (torch.tensor([[0.0, float("nan"), 0.0]]), 0.0, "non-finite"),
        (torch.tensor([[0.0, float("inf"), 0.0]]), 0.0, "non-finite"),
        (torch.zeros(2, 3), torch.tensor([0.0, float("nan")]), "non-finite"),
    ],
)
def test_bad_inputs_raise_value_error(x, t, match):
    gv = grid_value(bounded_grid(), multilinear)
    with pytest.raises(ValueError, match=match):
        gv.evaluate(x, t)


def test_constructor_checks():
    grid = bounded_grid()
    with pytest.raises(ValueError, match="do not match"):
        GridValue(grid, TIMES, torch.zeros(2, *grid.shape))
    with pytest.raises(ValueError, match="do not match"):
        GridValue(grid, TIMES, torch.zeros(3, 4, 7))
    with pytest.raises(ValueError, match="strictly increasing"):
        GridValue(grid, torch.tensor([0.0, -1.0, -0.5]), torch.zeros(3, *grid.shape))


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_evaluate_one_is_the_batched_interpolant(dtype):
    # A 4-D grid with every kind of axis (bounded, periodic, two stretched), random data,
    # states inside, outside, on the periodic seam and times beyond both ends: the numpy
    # single-state path must give what the torch batched path gives.
    grid = Grid(
        (
            Axis(-1.9, 1.9, 6),
            Axis(-math.pi, math.pi, 7, periodic=True),
            Axis(-6.0, 6.0, 5, stretch=4.0, centre=0.0),
            Axis(-8.0, 8.0, 6, stretch=3.0, centre=1.0),
        )
    )
    rng = np.random.default_rng(7)
    times = torch.tensor([-2.0, -1.2, -0.5, 0.0], dtype=torch.float64)
    gv = GridValue(grid, times, torch.tensor(rng.standard_normal((4, *grid.shape)), dtype=dtype))
    lo = np.array([-1.9, -math.pi, -6.0, -8.0])
    x = rng.uniform(lo - 0.5, -lo + 0.5, (400, 4))
    x[:20, 1] = math.pi - 1e-12
    x[20:40, 1] = -math.pi
    x[40:60, 1] += 4 * math.pi
    x[60:70] = grid.states().reshape(-1, 4)[rng.integers(0, 6 * 7 * 5 * 6, 10)].numpy()
    t = rng.uniform(-2.5, 0.5, 400)
    t[:10] = times.numpy()[rng.integers(0, 4, 10)]
    ev = gv.evaluate(torch.tensor(x), torch.tensor(t))
    for i in range(len(x)):
        v, vt, g = gv.evaluate_one(x[i], float(t[i]))
        assert v == pytest.approx(float(ev.value[i]), abs=1e-5 if dtype == torch.float32 else 1e-11)
        assert vt == pytest.approx(float(ev.dvdt[i]), abs=1e-4 if dtype == torch.float32 else 1e-10)
        np.testing.assert_allclose(
            g, ev.grad[i].numpy(), atol=1e-4 if dtype == torch.float32 else 1e-10
        )
    # values_at: the same interpolant over many states at one time, per time
    for tk in (-2.5, -1.2, -0.73, 0.0, 0.4):
        many = gv.values_at(x, tk)
        one = [gv.evaluate_one(xi, tk)[0] for xi in x]
        np.testing.assert_allclose(many, one, atol=1e-5 if dtype == torch.float32 else 1e-11)
        shifted = ShiftedValue(gv, 0.3).values_at(x, tk)
        np.testing.assert_allclose(shifted, many - 0.3, atol=1e-12)


def test_evaluate_one_of_a_spliced_and_shifted_value_is_the_batched_interpolant():
    # Table 1's value: a dense end spliced in (unevenly spaced slices) and V - delta, on a
    # grid with a periodic and a stretched axis; states inside, outside and on the seam,
    # times inside the dense end, in the long part and beyond both ends of the horizon.
    grid = Grid(
        (
            Axis(-1.9, 1.9, 5),
            Axis(-math.pi, math.pi, 6, periodic=True),
            Axis(-6.0, 6.0, 5, stretch=4.0, centre=0.0),
            Axis(-8.0, 8.0, 4),
        )
    )
    rng = np.random.default_rng(3)
    long_times = torch.tensor([-2.0, -1.5, -1.0, -0.5, 0.0], dtype=torch.float64)
    end_times = torch.linspace(-0.6, 0.0, 13, dtype=torch.float64)
    long = GridValue(grid, long_times, torch.tensor(rng.standard_normal((5, *grid.shape))))
    end = GridValue(grid, end_times, torch.tensor(rng.standard_normal((13, *grid.shape))))
    spliced = splice_end(long, end)
    assert spliced.times.numel() == 3 + 13  # -2, -1.5, -1 kept, then the dense end
    lo = np.array([-1.9, -math.pi, -6.0, -8.0])
    x = rng.uniform(lo - 0.7, -lo + 0.7, (300, 4))
    x[:15, 1] = math.pi - 1e-13  # the cell that closes the circle
    x[15:30, 1] -= 6 * math.pi
    t = rng.uniform(-3.0, 0.4, 300)
    t[:12] = end_times.numpy()[:12]
    t[12:20] = -2.0 - rng.uniform(0.0, 1.0, 8)  # frozen beyond the horizon
    for fn in (spliced, ShiftedValue(spliced, 0.05)):
        ev = fn.evaluate(torch.tensor(x), torch.tensor(t))
        for i in range(len(x)):
            v, vt, g = fn.evaluate_one(x[i], float(t[i]))
            assert v == pytest.approx(float(ev.value[i]), abs=1e-12)
            assert vt == pytest.approx(float(ev.dvdt[i]), abs=1e-10)
            np.testing.assert_allclose(g, ev.grad[i].numpy(), rtol=0, atol=1e-10)
        assert all(fn.evaluate_one(x[i], float(t[i]))[1] == 0.0 for i in range(12, 20))
        many = fn.values_at(x, -0.37)
        np.testing.assert_allclose(
            many, fn.value(torch.tensor(x), -0.37).numpy(), rtol=0, atol=1e-12
        )


@pytest.mark.parametrize("periodic", [(), (0, 2)])
def test_values_at_without_or_with_apart_periodic_axes_is_the_batched_interpolant(periodic):
    # values_at's other branches: no periodic axis, and periodic axes that are not adjacent
    axes = tuple(
        Axis(-math.pi, math.pi, n, periodic=True) if i in periodic else Axis(-2.0, 1.5, n)
        for i, n in enumerate((5, 4, 6))
    )
    grid = Grid(axes)
    rng = np.random.default_rng(5)
    times = torch.tensor([-1.0, -0.4, 0.0], dtype=torch.float64)
    gv = GridValue(grid, times, torch.tensor(rng.standard_normal((3, *grid.shape))))
    x = rng.uniform(-4.0, 4.0, (200, 3))
    x[:10, 0] = math.pi - 1e-13
    for t in (-1.3, -0.7, 0.0):
        np.testing.assert_allclose(
            gv.values_at(x, t), gv.value(torch.tensor(x), t).numpy(), rtol=0, atol=1e-12
        )
